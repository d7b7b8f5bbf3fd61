// Pictures of training results, drawn with OpenCV: loss curves and learned
// maps. No LibTorch here: callers pass plain arrays.
#ifndef DCM_TRAINER_PLOTS_H_
#define DCM_TRAINER_PLOTS_H_

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dcm::trainer {

// One named curve: y values at x = 0, 1, 2, ... (e.g. per epoch).
struct Series {
  std::string name;
  std::vector<double> values;
};

// Draws `series` as line plots in one panel each (own y range, shared x),
// stacked vertically, with the title and the final value of each curve, and
// writes the PNG to `path`. Non-finite values are skipped.
absl::Status WriteLinePlots(const std::string& path, const std::string& title,
                            const std::vector<Series>& series);

// Returns an 8-bit BGR picture of a feature map with `channels` channels
// stored channel-major ([channels][rows][cols]): its first three principal
// components (over pixels) scaled to [0, 255] as R, G, B. Fewer than three
// channels use what there is. INVALID_ARGUMENT on a size mismatch.
absl::StatusOr<cv::Mat> PrincipalComponentsImage(const std::vector<float>& data,
                                                 int channels, int rows,
                                                 int cols);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_PLOTS_H_
