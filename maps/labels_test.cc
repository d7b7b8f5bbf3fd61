#include "maps/labels.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "maps/test_util.h"

namespace dcm::maps {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

constexpr int kW = 40;
constexpr int kH = 30;
const cv::Size kSize(kW, kH);

// Options that keep everything: no margin, full coverage.
LabelOptions Exact() { return {.margin_px = 0, .coverage = 1.0}; }

class LabelsTest : public ::testing::Test {
 protected:
  // Writes `mask` as <dir>/<name> and returns `name`.
  std::string Write(const std::string& name, const cv::Mat& mask) {
    EXPECT_TRUE(cv::imwrite(dir_ + "/" + name, mask));
    return name;
  }

  absl::StatusOr<LabelLayers> Build(const json& labels,
                                    const LabelOptions& options,
                                    cv::Size size = kSize) {
    absl::StatusOr<LabelSpec> spec = ParseLabelSpec(labels);
    if (!spec.ok()) return spec.status();
    return BuildLabels(*spec, dir_, size, options);
  }

  const testing_util::TestDir tmp_;
  const std::string dir_ = tmp_.path();
};

// Left half (columns 0..19) 1, right half 0.
cv::Mat HalfMask() {
  cv::Mat m(kSize, CV_8UC1, cv::Scalar(0));
  m.colRange(0, kW / 2).setTo(1);
  return m;
}

int At(const cv::Mat& layer, int row, int col) {
  return layer.at<schar>(row, col);
}

TEST_F(LabelsTest, MaskValuesGivePositiveAndNegative) {
  Write("half.png", HalfMask());
  const json labels = {
      {"walkable",
       {{{"mask", "half.png"}, {"positive", {1}}, {"negative", {0}}}}},
      {"obstacle", {{{"mask", "half.png"}, {"positive", "nonzero"}}}}};
  absl::StatusOr<LabelLayers> layers = Build(labels, Exact());
  ASSERT_TRUE(layers.ok()) << layers.status();
  ASSERT_EQ(layers->walkable.type(), CV_8SC1);
  ASSERT_EQ(layers->walkable.size(), kSize);
  const LayerStats walkable = ComputeLayerStats(layers->walkable);
  EXPECT_EQ(walkable.positive, kW / 2 * kH);
  EXPECT_EQ(walkable.negative, kW / 2 * kH);
  EXPECT_EQ(walkable.unlabelled, 0);
  EXPECT_EQ(At(layers->walkable, 5, 0), 1);
  EXPECT_EQ(At(layers->walkable, 5, kW - 1), -1);
  const LayerStats obstacle = ComputeLayerStats(layers->obstacle);
  EXPECT_EQ(obstacle.positive, kW / 2 * kH);
  EXPECT_EQ(obstacle.negative, 0);
  EXPECT_DOUBLE_EQ(obstacle.labelled_fraction(), 0.5);
}

TEST_F(LabelsTest, MarginLeavesABandAtBoundariesButNotAtImageEdges) {
  Write("half.png", HalfMask());
  const json labels = {
      {"walkable",
       {{{"mask", "half.png"}, {"positive", {1}}, {"negative", {0}}}}}};
  LabelOptions options = Exact();
  options.margin_px = 2;
  absl::StatusOr<LabelLayers> layers = Build(labels, options);
  ASSERT_TRUE(layers.ok()) << layers.status();
  // Boundary between columns 19 and 20: columns 18..21 are within 2 px of
  // the other region.
  for (int row : {0, 15, kH - 1}) {
    EXPECT_EQ(At(layers->walkable, row, 0), 1) << row;
    EXPECT_EQ(At(layers->walkable, row, 17), 1) << row;
    for (int col = 18; col <= 21; ++col)
      EXPECT_EQ(At(layers->walkable, row, col), 0) << col;
    EXPECT_EQ(At(layers->walkable, row, 22), -1) << row;
    EXPECT_EQ(At(layers->walkable, row, kW - 1), -1) << row;
  }
  // A per-source margin overrides the option.
  const json override_labels = {{"walkable",
                                 {{{"mask", "half.png"},
                                   {"positive", {1}},
                                   {"negative", {0}},
                                   {"margin_px", 0}}}}};
  layers = Build(override_labels, options);
  ASSERT_TRUE(layers.ok()) << layers.status();
  EXPECT_EQ(ComputeLayerStats(layers->walkable).unlabelled, 0);
}

TEST_F(LabelsTest, ABoundaryBandVetoesOtherSources) {
  Write("half.png", HalfMask());
  Write("ones.png", cv::Mat(kSize, CV_8UC1, cv::Scalar(1)));
  const json labels = {
      {"walkable",
       {{{"mask", "half.png"}, {"positive", {1}}, {"margin_px", 2}},
        {{"mask", "ones.png"}, {"positive", {1}}}}}};
  absl::StatusOr<LabelLayers> layers = Build(labels, Exact());
  ASSERT_TRUE(layers.ok()) << layers.status();
  // half.png's band (columns 18..21) wins over ones.png's positive label.
  EXPECT_EQ(At(layers->walkable, 9, 17), 1);
  EXPECT_EQ(At(layers->walkable, 9, 18), 0);
  EXPECT_EQ(At(layers->walkable, 9, 21), 0);
  EXPECT_EQ(At(layers->walkable, 9, 22), 1);
  EXPECT_EQ(ComputeLayerStats(layers->walkable).unlabelled, 4 * kH);
}

TEST_F(LabelsTest, DisagreementsAndVetoesBecomeUnlabelled) {
  Write("half.png", HalfMask());
  cv::Mat top(kSize, CV_8UC1, cv::Scalar(0));
  top.rowRange(0, 10).setTo(7);
  Write("top.png", top);
  cv::Mat spot(kSize, CV_8UC1, cv::Scalar(0));
  spot.at<uchar>(25, 10) = 2;
  Write("spot.png", spot);
  const json labels = {
      {"walkable",
       {{{"mask", "half.png"}, {"positive", {1}}},
        {{"mask", "half.png"}, {"positive", {1}}},
        {{"mask", "top.png"}, {"negative", {7}}},
        {{"mask", "spot.png"}, {"unlabelled", {2}}, {"margin_px", 1}}}}};
  absl::StatusOr<LabelLayers> layers = Build(labels, Exact());
  ASSERT_TRUE(layers.ok()) << layers.status();
  const cv::Mat& w = layers->walkable;
  EXPECT_EQ(At(w, 5, 5), 0);    // half.png +, top.png -: they disagree.
  EXPECT_EQ(At(w, 5, 30), -1);  // top.png - only.
  EXPECT_EQ(At(w, 20, 5), 1);   // half.png + twice: agreement.
  EXPECT_EQ(At(w, 20, 30), 0);  // No source labels it.
  EXPECT_EQ(At(w, 25, 10), 0);  // Vetoed by spot.png.
  EXPECT_EQ(At(w, 24, 10), 0);  // The veto grown by its 1 px margin.
  EXPECT_EQ(At(w, 22, 10), 1);  // Beyond it.
}

TEST_F(LabelsTest, EnclosedKeepsOnlyRegionsAwayFromTheImageEdge) {
  cv::Mat mask(kSize, CV_8UC1, cv::Scalar(1));
  mask(cv::Rect(0, 0, 5, 5)).setTo(0);    // A corner: touches the edge.
  mask(cv::Rect(10, 10, 6, 4)).setTo(0);  // A hole: a bench.
  Write("walk.png", mask);
  const json labels = {
      {"obstacle",
       {{{"mask", "walk.png"}, {"positive", {0}}, {"enclosed", true}}}}};
  absl::StatusOr<LabelLayers> layers = Build(labels, Exact());
  ASSERT_TRUE(layers.ok()) << layers.status();
  EXPECT_EQ(ComputeLayerStats(layers->obstacle).positive, 24);
  EXPECT_EQ(At(layers->obstacle, 12, 12), 1);
  EXPECT_EQ(At(layers->obstacle, 2, 2), 0);
}

TEST_F(LabelsTest, AValueInBothListsIsUnlabelled) {
  Write("half.png", HalfMask());
  const json labels = {
      {"obstacle",
       {{{"mask", "half.png"}, {"positive", {0, 1}}, {"negative", {1}}}}}};
  absl::StatusOr<LabelLayers> layers = Build(labels, Exact());
  ASSERT_TRUE(layers.ok()) << layers.status();
  EXPECT_EQ(At(layers->obstacle, 3, 3), 0);
  EXPECT_EQ(At(layers->obstacle, 3, kW - 3), 1);
  EXPECT_EQ(ComputeLayerStats(layers->walkable).unlabelled,
            kW * kH);  // No sources.
}

TEST_F(LabelsTest, CoverageKeepsADeterministicFractionOfTiles) {
  const cv::Size size(64, 48);  // 8 x 6 = 48 tiles of 8 px.
  Write("ones.png", cv::Mat(size, CV_8UC1, cv::Scalar(1)));
  const json labels = {
      {"walkable", {{{"mask", "ones.png"}, {"positive", {1}}}}}};
  LabelOptions options{
      .margin_px = 0, .coverage = 0.25, .tile_px = 8, .seed = 42};
  absl::StatusOr<LabelLayers> a = Build(labels, options, size);
  absl::StatusOr<LabelLayers> b = Build(labels, options, size);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
  EXPECT_EQ(ComputeLayerStats(a->walkable).positive, 12 * 64);
  EXPECT_EQ(cv::countNonZero(a->kept_tiles), 12 * 64);
  EXPECT_EQ(cv::countNonZero(a->walkable != b->walkable), 0);
  // Labels survive exactly inside the kept tiles, and whole tiles are kept.
  EXPECT_EQ(cv::countNonZero((a->walkable == 1) != (a->kept_tiles == 255)), 0);
  for (int ty = 0; ty < 6; ++ty) {
    for (int tx = 0; tx < 8; ++tx) {
      const int kept =
          cv::countNonZero(a->kept_tiles(cv::Rect(8 * tx, 8 * ty, 8, 8)));
      EXPECT_TRUE(kept == 0 || kept == 64) << tx << "," << ty;
    }
  }
  options.seed = 43;
  absl::StatusOr<LabelLayers> c = Build(labels, options, size);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(ComputeLayerStats(c->walkable).positive, 12 * 64);
  EXPECT_GT(cv::countNonZero(a->kept_tiles != c->kept_tiles), 0);

  options.coverage = 1.0;
  EXPECT_EQ(ComputeLayerStats(Build(labels, options, size)->walkable).positive,
            64 * 48);
  options.coverage = 0.0;
  EXPECT_EQ(ComputeLayerStats(Build(labels, options, size)->walkable).positive,
            0);
}

TEST_F(LabelsTest, LargerMaskIsCroppedSmallerIsRefused) {
  cv::Mat big(kH + 10, kW + 16, CV_8UC1, cv::Scalar(1));
  big.colRange(kW, kW + 16).setTo(0);  // Beyond the reference image.
  big.rowRange(kH, kH + 10).setTo(0);
  big.at<uchar>(3, 4) = 0;
  Write("big.png", big);
  const json labels = {
      {"walkable",
       {{{"mask", "big.png"}, {"positive", {1}}, {"negative", {0}}}}}};
  absl::StatusOr<LabelLayers> layers = Build(labels, Exact());
  ASSERT_TRUE(layers.ok()) << layers.status();
  EXPECT_EQ(layers->walkable.size(), kSize);
  EXPECT_EQ(ComputeLayerStats(layers->walkable).negative, 1);
  EXPECT_EQ(At(layers->walkable, 3, 4), -1);

  Write("small.png", cv::Mat(kH, kW - 1, CV_8UC1, cv::Scalar(1)));
  const json small = {
      {"walkable", {{{"mask", "small.png"}, {"positive", {1}}}}}};
  const absl::Status status = Build(small, Exact()).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("small.png"));
  EXPECT_THAT(status.message(), HasSubstr("smaller"));
  EXPECT_THAT(status.message(), HasSubstr("labels.walkable[0]"));
}

TEST_F(LabelsTest, MaskFormats) {
  cv::Mat deep(kSize, CV_16UC1, cv::Scalar(1000));
  Write("deep.png", deep);
  Write("colour.png", cv::Mat(kSize, CV_8UC3, cv::Scalar(1, 2, 3)));
  absl::StatusOr<LabelLayers> layers = Build(
      {{"obstacle", {{{"mask", "deep.png"}, {"positive", {1000}}}}}}, Exact());
  ASSERT_TRUE(layers.ok()) << layers.status();
  EXPECT_EQ(ComputeLayerStats(layers->obstacle).positive, kW * kH);

  absl::Status status =
      Build({{"obstacle", {{{"mask", "colour.png"}, {"positive", {1}}}}}},
            Exact())
          .status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("single-channel"));
  status = Build({{"obstacle", {{{"mask", "none.png"}, {"positive", {1}}}}}},
                 Exact())
               .status();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(status.message(), HasSubstr("none.png"));
}

TEST_F(LabelsTest, RefusesBadOptions) {
  const LabelSpec spec;
  EXPECT_FALSE(BuildLabels(spec, dir_, kSize, {.margin_px = -1}).ok());
  EXPECT_FALSE(BuildLabels(spec, dir_, kSize, {.coverage = 1.5}).ok());
  EXPECT_FALSE(BuildLabels(spec, dir_, kSize, {.tile_px = 0}).ok());
  EXPECT_FALSE(BuildLabels(spec, dir_, cv::Size(0, 3), {}).ok());
}

TEST(ParseLabelSpecTest, ParsesAndRoundTrips) {
  const json labels = json::parse(R"({
    "walkable": [{"mask": "eth/walkable.png", "positive": [1], "negative": [0]}],
    "obstacle": [{"mask": "eth/map.png", "positive": "nonzero", "margin_px": 1},
                 {"mask": "eth/walkable.png", "negative": [1], "unlabelled": [5, 6]},
                 {"mask": "eth/walkable.png", "positive": [0], "enclosed": true},
                 {"polygons": "eth/extra.json"}]})");
  absl::StatusOr<LabelSpec> spec = ParseLabelSpec(labels);
  ASSERT_TRUE(spec.ok()) << spec.status();
  ASSERT_EQ(spec->walkable.size(), 1u);
  ASSERT_EQ(spec->obstacle.size(), 4u);
  EXPECT_EQ(spec->walkable[0].path, "eth/walkable.png");
  EXPECT_TRUE(spec->walkable[0].positive.Contains(1));
  EXPECT_FALSE(spec->walkable[0].positive.Contains(0));
  EXPECT_TRUE(spec->obstacle[0].positive.nonzero);
  EXPECT_EQ(spec->obstacle[0].margin_px, 1);
  EXPECT_FALSE(spec->obstacle[1].margin_px.has_value());
  EXPECT_TRUE(spec->obstacle[1].unlabelled.Contains(6));
  EXPECT_FALSE(spec->obstacle[1].enclosed);
  EXPECT_TRUE(spec->obstacle[2].enclosed);
  EXPECT_EQ(spec->obstacle[3].kind, LabelSource::Kind::kPolygons);
  EXPECT_EQ(LabelSpecToJson(*spec), labels);
}

TEST(ParseLabelSpecTest, ErrorsNameTheJsonPath) {
  struct Case {
    const char* json;
    const char* message;
  };
  const Case cases[] = {
      {R"([])", "labels: expected an object"},
      {R"({"walkabel": []})", "labels.walkabel: unknown label type"},
      {R"({"walkable": {}})", "labels.walkable: expected a list"},
      {R"({"walkable": [{"mask": "a.png", "postive": [1]}]})",
       "labels.walkable[0].postive"},
      {R"({"obstacle": [{"mask": "a.png", "polygons": "b.json"}]})",
       "labels.obstacle[0]: a source needs exactly one"},
      {R"({"obstacle": [{"positive": [1]}]})",
       "labels.obstacle[0]: a source needs exactly one"},
      {R"({"obstacle": [{"mask": "a.png"}]})",
       "needs \"positive\", \"negative\""},
      {R"({"obstacle": [{"mask": "a.png", "positive": [1, -2]}]})",
       "labels.obstacle[0].positive[1]"},
      {R"({"obstacle": [{"mask": "a.png", "positive": "all"}]})",
       "labels.obstacle[0].positive"},
      {R"({"obstacle": [{"mask": "", "positive": [1]}]})",
       "labels.obstacle[0].mask"},
      {R"({"obstacle": [{"polygons": "p.json", "positive": [1]}]})",
       "labels.obstacle[0].positive: unknown key"},
      {R"({"walkable": [{"mask": "a.png", "positive": [1], "margin_px": -1}]})",
       "labels.walkable[0].margin_px"},
      {R"({"walkable": [{"mask": "a.png", "positive": [1], "enclosed": 1}]})",
       "labels.walkable[0].enclosed: expected true or false"},
  };
  for (const Case& c : cases) {
    const absl::Status status = ParseLabelSpec(json::parse(c.json)).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << c.json;
    EXPECT_THAT(status.message(), HasSubstr(c.message)) << c.json;
  }
}

TEST(LayerStatsTest, FormatsCounts) {
  cv::Mat layer(1, 4, CV_8SC1);
  layer.at<schar>(0, 0) = 1;
  layer.at<schar>(0, 1) = -1;
  layer.at<schar>(0, 2) = -1;
  layer.at<schar>(0, 3) = 0;
  const LayerStats stats = ComputeLayerStats(layer);
  EXPECT_EQ(stats.positive, 1);
  EXPECT_EQ(stats.negative, 2);
  EXPECT_EQ(stats.unlabelled, 1);
  EXPECT_EQ(FormatLayerStats(stats),
            "+1 (25.0%) -2 (50.0%) unlabelled 1 (25.0%)");
}

TEST(OffWalkableDensityTest, RisesIntoLabelledObstaclesAndIgnoresUnlabelled) {
  // A 40 x 40 scene: walkable on the left half, an obstacle square on the
  // right labelled in the obstacle layer, the top rows unlabelled.
  cv::Mat walkable(40, 40, CV_8SC1, cv::Scalar(1));
  cv::Mat obstacle(40, 40, CV_8SC1, cv::Scalar(-1));
  walkable(cv::Rect(20, 0, 20, 40)).setTo(-1);
  obstacle(cv::Rect(20, 0, 20, 40)).setTo(1);
  walkable(cv::Rect(0, 0, 40, 5)).setTo(0);
  obstacle(cv::Rect(0, 0, 40, 5)).setTo(0);
  const cv::Mat d = OffWalkableDensity(walkable, obstacle, 2.0);
  ASSERT_EQ(d.type(), CV_32FC1);
  ASSERT_EQ(d.size(), walkable.size());
  // Far inside the walkable half: 0; at the edge about half the blur;
  // deeper inside the obstacle: more, and still rising 15 px in.
  EXPECT_NEAR(d.at<float>(20, 5), 0.0f, 1e-4);
  EXPECT_GT(d.at<float>(20, 19), 0.2f);
  EXPECT_GT(d.at<float>(20, 25), d.at<float>(20, 21));
  EXPECT_GT(d.at<float>(20, 35), d.at<float>(20, 30));
  EXPECT_NEAR(d.at<float>(20, 35) - d.at<float>(20, 34), 1.0f / 8, 0.02f);
  // Unlabelled rows count as walkable.
  EXPECT_NEAR(d.at<float>(0, 35), 0.0f, 0.05f);
  // A float layer (as the trainer holds them) gives the same image.
  cv::Mat wf, of;
  walkable.convertTo(wf, CV_32F);
  obstacle.convertTo(of, CV_32F);
  EXPECT_EQ(cv::norm(OffWalkableDensity(wf, of, 2.0), d, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace dcm::maps
