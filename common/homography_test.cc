#include "common/homography.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <filesystem>
#include <fstream>

namespace dcm {
namespace {

// ETH's H.txt (maps [row, col, 1] to world metres).
Eigen::Matrix3d EthH() {
  Eigen::Matrix3d h;
  h << 2.8128700e-02, 2.0091900e-03, -4.6693600e+00,  //
      8.0625700e-04, 2.5195500e-02, -5.0608800e+00,   //
      3.4555400e-04, 9.2512200e-05, 4.6255300e-01;
  return h;
}

TEST(HomographyTest, RowColOrderSwapsPixelAxes) {
  auto h = Homography::FromWorldFromPixel(EthH(), PixelOrder::kRowCol);
  ASSERT_TRUE(h.ok());
  // Hand computation: world = H * [row=100, col=300, 1] / w.
  const Eigen::Vector3d q = EthH() * Eigen::Vector3d(100, 300, 1);
  const Point2 w = h->PixelToWorld({300, 100});
  EXPECT_NEAR(w.x, q[0] / q[2], 1e-12);
  EXPECT_NEAR(w.y, q[1] / q[2], 1e-12);
}

TEST(HomographyTest, RoundTripsPixelsAndWorld) {
  auto h = Homography::FromWorldFromPixel(EthH(), PixelOrder::kRowCol);
  ASSERT_TRUE(h.ok());
  for (Point2 p : {Point2{0, 0}, Point2{639, 479}, Point2{320.5, 12.25}}) {
    const Point2 back = h->WorldToPixel(h->PixelToWorld(p));
    EXPECT_NEAR(back.x, p.x, 1e-9);
    EXPECT_NEAR(back.y, p.y, 1e-9);
  }
}

TEST(HomographyTest, WorldToPixelMatchesTheEwapConvention) {
  // The README convention: p = inv(H) [x, y, 1]; row = p0/p2, col = p1/p2.
  auto h = Homography::FromWorldFromPixel(EthH(), PixelOrder::kRowCol);
  ASSERT_TRUE(h.ok());
  const Eigen::Vector3d p =
      EthH().inverse() * Eigen::Vector3d(8.4568443, 3.5880664, 1);
  const Point2 px = h->WorldToPixel({8.4568443, 3.5880664});
  EXPECT_NEAR(px.y, p[0] / p[2], 1e-9);
  EXPECT_NEAR(px.x, p[1] / p[2], 1e-9);
}

TEST(HomographyTest, RejectsSingularMatrix) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  m(0, 0) = 1;
  EXPECT_EQ(
      Homography::FromWorldFromPixel(m, PixelOrder::kColRow).status().code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(HomographyTest, ReadFileReportsLineOfBadNumber) {
  const auto path = std::filesystem::temp_directory_path() / "dcm_bad_H.txt";
  {
    std::ofstream out(path);
    out << "1 0 0\n0 1 zero\n0 0 1\n";
  }
  auto h = Homography::ReadFile(path.string(), PixelOrder::kColRow);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find(":2: not a finite number"),
            std::string::npos)
      << h.status();
}

TEST(HomographyTest, ReadFileRejectsTooFewNumbers) {
  const auto path = std::filesystem::temp_directory_path() / "dcm_short_H.txt";
  {
    std::ofstream out(path);
    out << "1 0 0\n0 1 0\n";
  }
  auto h = Homography::ReadFile(path.string(), PixelOrder::kColRow);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find("expected 9 numbers, found 6"),
            std::string::npos);
}

}  // namespace
}  // namespace dcm
