#include "maps/render.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "maps/test_util.h"

namespace dcm::maps {
namespace {

cv::Mat TinyLayer() {
  cv::Mat layer(1, 3, CV_8SC1);
  layer.at<schar>(0, 0) = 1;
  layer.at<schar>(0, 1) = -1;
  layer.at<schar>(0, 2) = 0;
  return layer;
}

TEST(RenderLabelLayerTest, PositiveGreenNegativeRedRestDimmed) {
  const cv::Mat reference(1, 3, CV_8UC3, cv::Scalar(100, 100, 100));
  absl::StatusOr<cv::Mat> out = RenderLabelLayer(reference, TinyLayer());
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->type(), CV_8UC3);
  // Dimmed: 0.5 * 100 = 50. Labelled: 0.4 * 50 + 0.6 * 255 = 173, else 20.
  EXPECT_EQ(out->at<cv::Vec3b>(0, 0), cv::Vec3b(20, 173, 20));
  EXPECT_EQ(out->at<cv::Vec3b>(0, 1), cv::Vec3b(20, 20, 173));
  EXPECT_EQ(out->at<cv::Vec3b>(0, 2), cv::Vec3b(50, 50, 50));

  const cv::Mat grey(1, 3, CV_8UC1, cv::Scalar(100));
  out = RenderLabelLayer(grey, TinyLayer(), {.dim = 1.0, .alpha = 1.0});
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->at<cv::Vec3b>(0, 0), cv::Vec3b(0, 255, 0));
  EXPECT_EQ(out->at<cv::Vec3b>(0, 2), cv::Vec3b(100, 100, 100));
}

TEST(RenderLabelLayerTest, RefusesMismatchedInputs) {
  const cv::Mat reference(2, 3, CV_8UC3, cv::Scalar(0));
  EXPECT_EQ(RenderLabelLayer(reference, TinyLayer()).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(RenderLabelLayer(cv::Mat(1, 3, CV_32FC3), TinyLayer()).ok());
  EXPECT_FALSE(
      RenderLabelLayer(cv::Mat(1, 3, CV_8UC3), cv::Mat(1, 3, CV_8UC1)).ok());
}

TEST(WritePngTest, WritesALosslessFile) {
  const testing_util::TestDir tmp;
  const std::string path = tmp.path() + "/out.png";
  cv::Mat image(4, 5, CV_8UC3, cv::Scalar(1, 2, 3));
  image.at<cv::Vec3b>(2, 3) = cv::Vec3b(200, 0, 9);
  ASSERT_TRUE(WritePng(path, image).ok());
  const cv::Mat read = cv::imread(path, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(read.size(), image.size());
  EXPECT_EQ(cv::norm(read, image, cv::NORM_INF), 0.0);
  EXPECT_FALSE(WritePng(path, cv::Mat()).ok());
  EXPECT_FALSE(WritePng("/nonexistent-dir/x.png", image).ok());
}

TEST(DrawTracksTest, DrawsPolylinesInPixelCoordinates) {
  cv::Mat image(10, 12, CV_8UC3, cv::Scalar(0, 0, 0));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<std::vector<Point2>> tracks = {
      {{2, 5},
       {8, 5},
       {nan, 0},
       {10, 1}},          // A segment on row 5, a break, a dot.
      {{1, 1}, {1, 3}}};  // A segment on column 1.
  ASSERT_TRUE(DrawTracks(&image, tracks, cv::Scalar(255, 255, 255),
                         {.antialias = false})
                  .ok());
  cv::Mat grey;
  cv::extractChannel(image, grey, 0);
  for (int c = 2; c <= 8; ++c) EXPECT_EQ(grey.at<uchar>(5, c), 255) << c;
  EXPECT_EQ(grey.at<uchar>(5, 9), 0);
  EXPECT_EQ(grey.at<uchar>(4, 5), 0);
  EXPECT_EQ(grey.at<uchar>(1, 10), 255);  // The isolated point (x 10, y 1).
  EXPECT_EQ(grey.at<uchar>(2, 1), 255);
  EXPECT_EQ(grey.at<uchar>(1, 9), 0);  // Nothing joins the break.
  EXPECT_EQ(cv::countNonZero(grey), 7 + 1 + 3);

  ASSERT_TRUE(DrawTracks(&image, {{{6, 8}}}, cv::Scalar(0, 0, 255),
                         {.point_radius = 1, .antialias = false})
                  .ok());
  EXPECT_EQ(image.at<cv::Vec3b>(8, 6), cv::Vec3b(0, 0, 255));
  EXPECT_EQ(image.at<cv::Vec3b>(7, 6), cv::Vec3b(0, 0, 255));

  EXPECT_FALSE(DrawTracks(nullptr, tracks, cv::Scalar(1)).ok());
  cv::Mat floats(4, 4, CV_32FC1);
  EXPECT_FALSE(DrawTracks(&floats, tracks, cv::Scalar(1)).ok());
  EXPECT_FALSE(
      DrawTracks(&image, tracks, cv::Scalar(1), {.thickness = 0}).ok());
}

}  // namespace
}  // namespace dcm::maps
