#include "trainer/loo.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "absl/strings/str_cat.h"
#include "trainer/loo_summary.h"
#include "trainer/test_util.h"

namespace dcm::trainer {
namespace {

using testing::FreshTempDir;
using testing::WriteTemp;

// Rows "frame<TAB>ped<TAB>x<TAB>y" of pedestrian `ped` walking at 0.5 m per
// step from (ped, 1.23456789) over frames first, first + 10, ..., last.
std::string Rows(int ped, int first, int last) {
  std::string out;
  for (int f = first; f <= last; f += 10) {
    absl::StrAppend(&out, f, ".0\t", ped, ".0\t", ped + 0.05 * (f - first),
                    "\t1.23456789\n");
  }
  return out;
}

// A description of two recordings of one camera whose pixels are 10 per
// metre (x) and 20 per metre (y), and one recording of another camera.
constexpr char kDescription[] = R"({"scenes": [
  {"name": "rec1", "camera": "cam", "format": "sgan", "annotations": "rec1",
   "homography": {"world_from_pixel": [[0.1, 0, 0], [0, 0.05, 0], [0, 0, 1]]},
   "reference_image": "cam.png", "walkable_mask": "cam.png", "frame_step": 10},
  {"name": "rec2", "camera": "cam", "format": "sgan", "annotations": "rec2",
   "homography": {"world_from_pixel": [[0.1, 0, 0], [0, 0.05, 0], [0, 0, 1]]},
   "reference_image": "cam.png", "walkable_mask": "cam.png", "frame_step": 10},
  {"name": "rec3", "camera": "other", "format": "sgan", "annotations": "rec3",
   "homography": {"world_from_pixel": [[0.1, 0, 0], [0, 0.05, 0], [0, 0, 1]]},
   "reference_image": "cam.png", "walkable_mask": "cam.png", "frame_step": 10}
]})";

class LooTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = FreshTempDir("loo_test");
    source_.data_root = dir_ + "/loo";
    source_.image_root = dir_ + "/images";
    source_.description_file = WriteTemp(dir_, "loo.json", kDescription);
    std::filesystem::create_directories(source_.image_root);
    cv::imwrite(source_.image_root + "/cam.png",
                cv::Mat(100, 200, CV_8UC1, cv::Scalar(1)));
    // Training recording rec1: pedestrians 1 and 2 on frames 0..290 and 3 on
    // 0..190 (train); on val only pedestrian 1 (0 sequences: one is too
    // few), who walks on from the train file.
    WriteTemp(source_.data_root, "s/train/rec1_train.txt",
              Rows(1, 0, 290) + Rows(2, 0, 290) + Rows(3, 0, 190));
    WriteTemp(source_.data_root, "s/val/rec1_val.txt", Rows(1, 300, 490));
    // Test: two recordings of the same camera over the same frame ids.
    WriteTemp(source_.data_root, "s/test/rec1.txt",
              Rows(1, 0, 190) + Rows(2, 0, 190));
    WriteTemp(source_.data_root, "s/test/rec2.txt",
              Rows(1, 0, 190) + Rows(2, 0, 190) + Rows(3, 0, 180));
  }

  std::string dir_;
  LooSource source_;
};

TEST_F(LooTest, CountsSocialGansSequencesPerFile) {
  auto scene = LoadLooScene(source_, "s");
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_EQ(scene->training.size(), 1u);
  EXPECT_EQ(scene->training[0].spec.name, "rec1");
  ASSERT_EQ(scene->training[0].segments.size(), 2u);
  const std::vector<LooSplitCounts> counts =
      CountLooSplits(*scene, LooWindowOptions());
  ASSERT_EQ(counts.size(), 3u);
  // Train: 30 frames give 11 windows of 20; pedestrian 3 (20 frames) only
  // in the first. Windows across the train/val boundary count nowhere.
  EXPECT_EQ(counts[0].files, 1);
  EXPECT_EQ(counts[0].lines, 30 + 30 + 20);
  EXPECT_EQ(counts[0].sequences, 11);
  EXPECT_EQ(counts[0].samples, 11 * 2 + 1);
  EXPECT_EQ(counts[1].files, 1);
  EXPECT_EQ(counts[1].sequences, 0);
  // Test: one sequence per file; the files never join (rec2's third
  // pedestrian misses the last frame).
  EXPECT_EQ(counts[2].files, 2);
  EXPECT_EQ(counts[2].sequences, 2);
  EXPECT_EQ(counts[2].samples, 4);
}

TEST_F(LooTest, ATestFileOverTheSameFramesIsShiftedPastThePrevious) {
  auto scene = LoadLooScene(source_, "s");
  ASSERT_TRUE(scene.ok()) << scene.status();
  const SceneData& test = scene->test;
  EXPECT_EQ(test.spec.name, "s");
  ASSERT_EQ(test.segments.size(), 2u);
  EXPECT_EQ(test.segments[0].frame_shift, 0);
  EXPECT_EQ(test.segments[1].first_frame, 190 + 100 * 10);
  EXPECT_EQ(test.segments[1].agent_shift, 2);
  EXPECT_EQ(test.tracks.size(), 5u);
  // The training recording's val file continues its train file: ids kept,
  // so pedestrian 1 is one agent across the boundary.
  EXPECT_EQ(scene->training[0].segments[1].frame_shift, 0);
  EXPECT_EQ(scene->training[0].tracks[0].world.size(), 50u);
}

TEST_F(LooTest, RoundsToFourDecimalsAndKeepsMetresAndPixels) {
  auto scene = LoadLooScene(source_, "s");
  ASSERT_TRUE(scene.ok()) << scene.status();
  const Track& t = scene->test.tracks.front();
  EXPECT_EQ(t.world.begin()->second.y, 1.2346);
  EXPECT_NEAR(t.pixel.begin()->second.y, 1.2346 / 0.05, 1e-9);
  EXPECT_NEAR(t.pixel.begin()->second.x, 1 / 0.1, 1e-9);
}

TEST_F(LooTest, ErrorsNameTheFile) {
  WriteTemp(source_.data_root, "s/train/unknown_train.txt", Rows(1, 0, 10));
  auto scene = LoadLooScene(source_, "s");
  ASSERT_FALSE(scene.ok());
  EXPECT_NE(scene.status().message().find("unknown_train.txt"),
            std::string::npos)
      << scene.status();
  std::filesystem::remove(source_.data_root + "/s/train/unknown_train.txt");
  WriteTemp(source_.data_root, "s/train/rec1_train.txt", "0\t1\t2\n");
  scene = LoadLooScene(source_, "s");
  ASSERT_FALSE(scene.ok());
  EXPECT_NE(scene.status().message().find("rec1_train.txt:1:"),
            std::string::npos)
      << scene.status();
}

TEST_F(LooTest, ATestSceneHasOneCamera) {
  WriteTemp(source_.data_root, "s/test/rec3.txt", Rows(1, 0, 190));
  auto scene = LoadLooScene(source_, "s");
  ASSERT_FALSE(scene.ok());
  EXPECT_NE(scene.status().message().find("two cameras"), std::string::npos)
      << scene.status();
}

TEST_F(LooTest, UnknownTestSceneIsRefused) {
  source_.only = {"nope"};
  EXPECT_FALSE(LooSceneNames(source_).ok());
  source_.only = {};
  auto names = LooSceneNames(source_);
  ASSERT_TRUE(names.ok()) << names.status();
  EXPECT_EQ(*names, std::vector<std::string>{"s"});
}

TEST(LooPredictInMetresTest, ConstantVelocityIsInMetresUnderAProjectiveMap) {
  SceneData scene;
  auto h =
      Homography::FromWorldFromPixel((Eigen::Matrix3d() << 0.03, 0.002, -4.7,
                                      0.0008, 0.025, -5.1, 0.0003, 0.0001, 0.46)
                                         .finished(),
                                     PixelOrder::kRowCol);
  ASSERT_TRUE(h.ok()) << h.status();
  scene.homography = *h;
  std::vector<Point2> observed;
  for (int k = 0; k < 8; ++k)
    observed.push_back(scene.homography.WorldToPixel({1.0 + 0.4 * k, 2.0}));
  auto cv = MakeBaseline("cv");
  ASSERT_TRUE(cv.ok());
  auto metres = PredictInMetres(std::move(*cv));
  EXPECT_EQ(metres->name(), "cv");
  auto samples = metres->Predict(scene, {observed}, 12, 1);
  ASSERT_TRUE(samples.ok()) << samples.status();
  ASSERT_EQ((*samples)[0][0].size(), 12u);
  for (int k = 0; k < 12; ++k) {
    const Point2 p = scene.homography.PixelToWorld((*samples)[0][0][k]);
    EXPECT_NEAR(p.x, 1.0 + 0.4 * (8 + k), 1e-9);
    EXPECT_NEAR(p.y, 2.0, 1e-9);
  }
}

}  // namespace
}  // namespace dcm::trainer
