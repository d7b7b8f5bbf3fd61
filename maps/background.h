// Temporal-median background ("reference image") builder: the per-pixel,
// per-channel median of many frames of a static camera removes the people who
// walk through the scene (the paper's Fig. 3).
#ifndef DCM_MAPS_BACKGROUND_H_
#define DCM_MAPS_BACKGROUND_H_

#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace dcm::maps {

struct BackgroundOptions {
  // Largest number of frames that are kept in memory. When more are available
  // this many are sampled evenly: frame floor((2j + 1) * n / (2k)) for
  // j = 0..k-1, i.e. the middle of k equal slices of the sequence. Memory is
  // about max_frames * rows * cols * channels bytes (64 frames of 720x576 BGR:
  // 80 MB). Must be >= 1. Default: 64.
  int max_frames = 64;
  // Called by MedianOfFolder / MedianOfVideo after each sampled frame is
  // loaded, as progress(done, total). Optional; may be empty. Called on the
  // calling thread.
  std::function<void(int done, int total)> progress = nullptr;
};

// Returns the per-pixel, per-channel median of `frames`. All frames must be
// 8-bit (CV_8U, 1 to 4 channels) and of the same size and type, else
// INVALID_ARGUMENT naming the first bad index. With an even count the lower
// median is used (the (n/2)-th smallest of n values, 1-based), so every output
// value is one of the input values. If there are more than
// options.max_frames frames, only an even sample of them is used.
absl::StatusOr<cv::Mat> MedianOfFrames(const std::vector<cv::Mat>& frames,
                                       const BackgroundOptions& options = {});

// Returns the median of the image files in folder `dir` (not recursive),
// taken in byte-wise order of their file names. A file is a frame if its
// extension (any case) is one of .png .jpg .jpeg .bmp .tif .tiff .ppm .pgm
// .webp and its name does not start with '.'; every other entry is ignored.
// Frames are read as 8-bit BGR. NOT_FOUND if `dir` is missing or holds no
// frame; INVALID_ARGUMENT naming the file if a frame cannot be decoded or its
// size differs from the first frame's.
absl::StatusOr<cv::Mat> MedianOfFolder(const std::string& dir,
                                       const BackgroundOptions& options = {});

// Returns the median of the frames of the video file at `path`, read with
// cv::VideoCapture (8-bit BGR). Frames are sampled evenly over the frame
// count the container reports, or over a first counting pass when it reports
// none. NOT_FOUND if the file cannot be opened or has no frame; UNIMPLEMENTED
// when the library was built without OpenCV videoio.
absl::StatusOr<cv::Mat> MedianOfVideo(const std::string& path,
                                      const BackgroundOptions& options = {});

// Returns true if MedianOfVideo is available in this build.
bool HaveVideoSupport();

}  // namespace dcm::maps

#endif  // DCM_MAPS_BACKGROUND_H_
