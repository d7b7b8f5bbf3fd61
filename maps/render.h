// Pictures over a reference image: label layers in the colours of the
// paper's Table II (positive green, negative red) and tracks as polylines.
#ifndef DCM_MAPS_RENDER_H_
#define DCM_MAPS_RENDER_H_

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry.h"

namespace dcm::maps {

struct RenderOptions {
  // Factor applied to the reference image everywhere. Default: 0.5.
  double dim = 0.5;
  // Weight of the label colour on labelled pixels:
  // out = (1 - alpha) * dim * reference + alpha * colour. Default: 0.6.
  double alpha = 0.6;
  // BGR colours of positive and negative labels. Default: green, red.
  cv::Scalar positive_bgr{0, 255, 0};
  cv::Scalar negative_bgr{0, 0, 255};
};

// Returns a CV_8UC3 picture of `layer` (CV_8SC1, 1 / -1 / 0) over
// `reference` (CV_8UC3 BGR or CV_8UC1 grey) of the same size.
// INVALID_ARGUMENT on wrong types or sizes.
absl::StatusOr<cv::Mat> RenderLabelLayer(const cv::Mat& reference,
                                         const cv::Mat& layer,
                                         const RenderOptions& options = {});

// Writes `image` as a PNG file at `path`, atomically. INVALID_ARGUMENT if the
// image cannot be encoded; the error of the write otherwise.
absl::Status WritePng(const std::string& path, const cv::Mat& image);

struct TrackStyle {
  // Line thickness in pixels. Default: 1.
  int thickness = 1;
  // Radius of a filled dot drawn on every point; 0 draws none. Default: 0.
  int point_radius = 0;
  // Anti-aliased lines (cv::LINE_AA) instead of 8-connected ones.
  // Default: true.
  bool antialias = true;
};

// Draws each track as a polyline of `color` through its points onto `image`
// (CV_8UC3 or CV_8UC1, not null). Points are pixel coordinates, x = column,
// y = row, fractions allowed; parts outside the image are clipped. A
// non-finite point breaks its track into separate pieces; a piece of one point
// is drawn as a dot. INVALID_ARGUMENT on a bad image or style.
absl::Status DrawTracks(cv::Mat* image,
                        const std::vector<std::vector<Point2>>& tracks,
                        const cv::Scalar& color, const TrackStyle& style = {});

}  // namespace dcm::maps

#endif  // DCM_MAPS_RENDER_H_
