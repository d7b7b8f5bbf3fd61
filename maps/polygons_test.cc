#include "maps/polygons.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

#include "common/file.h"
#include "maps/labels.h"
#include "maps/test_util.h"

namespace dcm::maps {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

Polygon Square(double x0, double y0, double x1, double y1) {
  return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
}

TEST(RasterisePolygonsTest, FillsInsideAndEdges) {
  absl::StatusOr<cv::Mat> mask =
      RasterisePolygons({Square(2, 2, 5, 5)}, cv::Size(10, 8));
  ASSERT_TRUE(mask.ok()) << mask.status();
  ASSERT_EQ(mask->type(), CV_8UC1);
  ASSERT_EQ(mask->size(), cv::Size(10, 8));
  EXPECT_EQ(cv::countNonZero(*mask), 16);  // Columns and rows 2..5.
  EXPECT_EQ(mask->at<uchar>(3, 4), 255);   // (row 3, column 4).
  EXPECT_EQ(mask->at<uchar>(2, 2), 255);
  EXPECT_EQ(mask->at<uchar>(5, 5), 255);
  EXPECT_EQ(mask->at<uchar>(6, 6), 0);
  EXPECT_EQ(mask->at<uchar>(3, 1), 0);
}

TEST(RasterisePolygonsTest, XIsColumnAndOverlapsAreAUnion) {
  // A thin horizontal bar: x spans columns 1..8, y rows 1..2.
  const Polygon bar = Square(1, 1, 8, 2);
  absl::StatusOr<cv::Mat> mask = RasterisePolygons(
      {bar, Square(3, 0, 4, 3), {{0, 6}, {9, 6}, {0, 7.4}}}, cv::Size(10, 8));
  ASSERT_TRUE(mask.ok()) << mask.status();
  EXPECT_EQ(mask->at<uchar>(1, 8), 255);
  EXPECT_EQ(mask->at<uchar>(3, 8), 0);
  EXPECT_EQ(mask->at<uchar>(1, 3), 255);  // Inside both squares: still filled.
  EXPECT_EQ(mask->at<uchar>(0, 3), 255);
  EXPECT_EQ(mask->at<uchar>(6, 0), 255);  // The triangle.
  EXPECT_EQ(mask->at<uchar>(7, 1), 255);
  EXPECT_EQ(mask->at<uchar>(7, 5), 0);
  EXPECT_FALSE(RasterisePolygons({bar}, cv::Size(0, 4)).ok());
}

TEST(PolygonFileTest, WritesAndReadsBack) {
  const testing_util::TestDir tmp;
  const std::string path = tmp.path() + "/labels.json";
  PolygonAnnotation annotation;
  annotation.image_size = cv::Size(64, 48);
  annotation.walkable =
      PolygonLabels{.positive = {Square(1.5, 2, 30, 40), Square(0, 0, 3, 3)},
                    .negative = {},
                    .unlabelled = {Square(5, 5, 6, 6)}};
  annotation.obstacle =
      PolygonLabels{.positive = {}, .negative = {Square(40, 1, 60, 9)}};
  ASSERT_TRUE(WritePolygonFile(path, annotation).ok());
  absl::StatusOr<PolygonAnnotation> read = ReadPolygonFile(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_TRUE(*read == annotation);
  // The text is plain JSON with one polygon per line.
  const std::string text = *ReadFileToString(path);
  EXPECT_THAT(text, HasSubstr("[[1.5,2.0],[30.0,2.0],[30.0,40.0],[1.5,40.0]]"));

  annotation.obstacle.reset();
  ASSERT_TRUE(WritePolygonFile(path, annotation).ok());
  read = ReadPolygonFile(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_FALSE(read->obstacle.has_value());
}

TEST(PolygonFileTest, MalformedFilesAreRefusedWithThePath) {
  const testing_util::TestDir tmp;
  const std::string& dir = tmp.path();
  struct Case {
    const char* text;
    const char* message;
  };
  const Case cases[] = {
      {R"({"image_size": [10, 10], )", "invalid JSON"},
      {R"([1, 2])", "(root): expected an object"},
      {R"({"walkable": {}})", "image_size: missing"},
      {R"({"image_size": [10]})", "image_size: expected [width, height]"},
      {R"({"image_size": [10, 0]})", "image_size: expected [width, height]"},
      {R"({"image_size": [10, 10], "walkabel": {}})", "walkabel: unknown key"},
      {R"({"image_size": [10, 10], "walkable": {"positiv": []}})",
       "walkable.positiv: unknown key"},
      {R"({"image_size": [10, 10], "walkable": {"positive": [[[0, 0], [1, 1]]]}})",
       "walkable.positive[0]: a polygon needs at least 3 points, got 2"},
      {R"({"image_size": [10, 10], "obstacle": {"negative": [[[0,0],[1,0],[1,1]],
           [[0,0],[1,0],[2,2],[1,"x"]]]}})",
       "obstacle.negative[1][3]: expected [x, y]"},
      {R"({"image_size": [10, 10], "obstacle": {"negative": [[[0,0],[1,0],[1,1,2]]]}})",
       "obstacle.negative[0][2]: expected [x, y]"},
      {R"({"image_size": [10, 10], "obstacle": {"unlabelled": {"a": 1}}})",
       "obstacle.unlabelled: expected a list of polygons"},
      {R"({"image_size": [10, 10], "obstacle": {"positive": [[[0,0],[1,0],[1e9,1]]]}})",
       "obstacle.positive[0][2]: coordinates must be finite"},
  };
  int i = 0;
  for (const Case& c : cases) {
    const std::string path = dir + "/bad" + std::to_string(i++) + ".json";
    std::ofstream(path) << c.text;
    const absl::Status status = ReadPolygonFile(path).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << c.text;
    EXPECT_THAT(status.message(), HasSubstr(path + ": ")) << c.text;
    EXPECT_THAT(status.message(), HasSubstr(c.message)) << c.text;
  }
  EXPECT_EQ(ReadPolygonFile(dir + "/missing.json").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(PolygonFileTest, BuildsLabelLayers) {
  const testing_util::TestDir tmp;
  const std::string& dir = tmp.path();
  PolygonAnnotation annotation;
  annotation.image_size = cv::Size(24, 20);
  annotation.walkable = PolygonLabels{.positive = {Square(0, 0, 11, 19)},
                                      .negative = {Square(12, 0, 23, 19)}};
  ASSERT_TRUE(WritePolygonFile(dir + "/scene.json", annotation).ok());
  const json labels = {{"walkable", {{{"polygons", "scene.json"}}}}};
  absl::StatusOr<LabelSpec> spec = ParseLabelSpec(labels);
  ASSERT_TRUE(spec.ok()) << spec.status();

  // A reference image of 20x16 (smaller than the annotation): crop.
  absl::StatusOr<LabelLayers> layers = BuildLabels(
      *spec, dir, cv::Size(20, 16), {.margin_px = 1, .coverage = 1.0});
  ASSERT_TRUE(layers.ok()) << layers.status();
  const cv::Mat& w = layers->walkable;
  EXPECT_EQ(w.at<schar>(8, 5), 1);
  EXPECT_EQ(w.at<schar>(8, 10), 1);
  EXPECT_EQ(w.at<schar>(8, 11), 0);  // Margin band at the 11 | 12 edge.
  EXPECT_EQ(w.at<schar>(8, 12), 0);
  EXPECT_EQ(w.at<schar>(8, 13), -1);
  EXPECT_EQ(w.at<schar>(0, 19), -1);  // The image edge is no boundary.

  // A larger reference image than the annotation is refused.
  absl::Status status = BuildLabels(*spec, dir, cv::Size(30, 20), {}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("smaller than the reference image"));
  // Listed for a type the file has no section for.
  spec->obstacle = spec->walkable;
  status = BuildLabels(*spec, dir, cv::Size(20, 16), {}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("no \"obstacle\" section"));
}

}  // namespace
}  // namespace dcm::maps
