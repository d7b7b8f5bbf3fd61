#include "trainer/plots.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

namespace dcm::trainer {
namespace {

TEST(PlotsTest, LinePlotsWriteOnePanelPerSeries) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "dcm_plots_test.png").string();
  ASSERT_TRUE(
      WriteLinePlots(
          path, "losses",
          {{"g", {3, 2, 1.5, 1.2}}, {"d", {1, NAN, 0.8, 0.7}}, {"flat", {1}}})
          .ok());
  const cv::Mat image = cv::imread(path);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.rows, 30 + 3 * 150 + 20);
  EXPECT_FALSE(WriteLinePlots(path, "none", {}).ok());
}

TEST(PlotsTest, PrincipalComponentsSeparateTheDominantPattern) {
  // Two channels that both encode "left half vs right half", plus a weak
  // noise-free third channel: the first component must split the halves.
  const int rows = 4, cols = 6;
  std::vector<float> data(3 * rows * cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const float half = c < cols / 2 ? -1.f : 1.f;
      data[0 * rows * cols + r * cols + c] = 3 * half;
      data[1 * rows * cols + r * cols + c] = -2 * half;
      data[2 * rows * cols + r * cols + c] = 0.1f * r;
    }
  }
  auto image = PrincipalComponentsImage(data, 3, rows, cols);
  ASSERT_TRUE(image.ok()) << image.status();
  const int left = image->at<cv::Vec3b>(0, 0)[2],
            right = image->at<cv::Vec3b>(0, cols - 1)[2];
  EXPECT_EQ(std::abs(left - right), 255);
  // Rows differ only in the third channel: red is constant down a column.
  EXPECT_EQ(image->at<cv::Vec3b>(0, 0)[2],
            image->at<cv::Vec3b>(rows - 1, 0)[2]);
  EXPECT_FALSE(PrincipalComponentsImage(data, 2, rows, cols).ok());
}

}  // namespace
}  // namespace dcm::trainer
