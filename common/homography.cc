#include "common/homography.h"

#include <Eigen/LU>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "absl/strings/str_cat.h"

namespace dcm {
namespace {

Point2 Apply(const Eigen::Matrix3d& m, Point2 p) {
  const Eigen::Vector3d q = m * Eigen::Vector3d(p.x, p.y, 1.0);
  return {q[0] / q[2], q[1] / q[2]};
}

}  // namespace

Homography::Homography() : Homography(Eigen::Matrix3d::Identity()) {}

Homography::Homography(const Eigen::Matrix3d& world_from_pixel)
    : world_from_pixel_(world_from_pixel),
      pixel_from_world_(world_from_pixel.inverse()) {}

absl::StatusOr<Homography> Homography::FromWorldFromPixel(
    const Eigen::Matrix3d& m, PixelOrder order) {
  if (!m.allFinite())
    return absl::InvalidArgumentError("homography has non-finite entries");
  Eigen::Matrix3d col_row = m;
  if (order == PixelOrder::kRowCol) {
    // m * [row, col, 1] == (m * swap) * [col, row, 1].
    col_row.col(0) = m.col(1);
    col_row.col(1) = m.col(0);
  }
  const double det = col_row.determinant();
  const double scale = col_row.cwiseAbs().maxCoeff();
  if (!(std::abs(det) > 1e-12 * scale * scale * scale)) {
    return absl::InvalidArgumentError("homography is singular");
  }
  return Homography(col_row);
}

absl::StatusOr<Homography> Homography::ReadFile(const std::string& path,
                                                PixelOrder order) {
  std::ifstream in(path);
  if (!in)
    return absl::NotFoundError(
        absl::StrCat(path, ": cannot open homography file"));
  Eigen::Matrix3d m;
  int count = 0;
  int line_no = 0;
  std::string line;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream fields(line);
    std::string token;
    while (fields >> token) {
      if (count == 9) {
        return absl::InvalidArgumentError(absl::StrCat(
            path, ":", line_no, ": more than 9 numbers in a 3x3 homography"));
      }
      char* end = nullptr;
      const double v = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0' || !std::isfinite(v)) {
        return absl::InvalidArgumentError(absl::StrCat(
            path, ":", line_no, ": not a finite number: '", token, "'"));
      }
      m(count / 3, count % 3) = v;
      ++count;
    }
  }
  if (count != 9) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ":", line_no, ": expected 9 numbers, found ", count));
  }
  auto h = FromWorldFromPixel(m, order);
  if (!h.ok())
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", h.status().message()));
  return h;
}

Point2 Homography::PixelToWorld(Point2 pixel) const {
  return Apply(world_from_pixel_, pixel);
}

Point2 Homography::WorldToPixel(Point2 world) const {
  return Apply(pixel_from_world_, world);
}

}  // namespace dcm
