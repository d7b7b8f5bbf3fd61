// A planar homography between image pixels and world metres.
#ifndef DCM_COMMON_HOMOGRAPHY_H_
#define DCM_COMMON_HOMOGRAPHY_H_

#include <Eigen/Core>
#include <string>

#include "absl/status/statusor.h"
#include "common/geometry.h"

namespace dcm {

// Order of the pixel coordinates a homography file multiplies.
enum class PixelOrder {
  kColRow,  // [col, row, 1]: the usual (x, y) image convention.
  kRowCol,  // [row, col, 1]: what the EWAP (ETH/HOTEL) H.txt files use.
};

// Maps image pixels (x = column, y = row) to world metres and back.
// Immutable and cheap to copy; thread-safe.
class Homography {
 public:
  // Identity mapping (pixels are metres).
  Homography();

  // Returns the homography whose matrix maps homogeneous pixels, ordered as
  // `order`, to homogeneous world points. Fails with INVALID_ARGUMENT if the
  // matrix is singular or not finite.
  static absl::StatusOr<Homography> FromWorldFromPixel(const Eigen::Matrix3d& m,
                                                       PixelOrder order);

  // Reads a 3x3 matrix of nine whitespace-separated numbers from `path` (the
  // H.txt format) and calls FromWorldFromPixel. Errors name the file and line.
  static absl::StatusOr<Homography> ReadFile(const std::string& path,
                                             PixelOrder order);

  // Returns the world point (metres) of image pixel `pixel`.
  Point2 PixelToWorld(Point2 pixel) const;
  // Returns the image pixel of world point `world`.
  Point2 WorldToPixel(Point2 world) const;

  // The matrix acting on [col, row, 1].
  const Eigen::Matrix3d& world_from_pixel() const { return world_from_pixel_; }

 private:
  Homography(const Eigen::Matrix3d& world_from_pixel);

  Eigen::Matrix3d world_from_pixel_;
  Eigen::Matrix3d pixel_from_world_;
};

}  // namespace dcm

#endif  // DCM_COMMON_HOMOGRAPHY_H_
