// Checks the loaders against the real ETH/UCY files: the per-scene counts of
// ../shared/data/ethucy/README.md, the coordinate conventions (tracks land on
// the walkable masks) and the Social GAN files as a second reading; and the
// leave-one-scene-out protocol against ../shared/data/ethucy_loo/README.md
// (counts, constant velocity, every recording on its camera's mask).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <set>
#include <string>

#include "absl/strings/str_cat.h"
#include "tests/testing/paths.h"
#include "trainer/dataset.h"
#include "trainer/evaluate.h"
#include "trainer/loo.h"
#include "trainer/loo_summary.h"
#include "trainer/scene_spec.h"
#include "trainer/summary.h"
#include "trainer/windows.h"

namespace dcm::trainer {
namespace {

std::string DataRoot() { return testing::EthUcyRoot(); }

class RealDataTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(DataRoot() + "/eth/obsmat.txt")) {
      GTEST_SKIP() << "real ETH/UCY data not found at " << DataRoot()
                   << " (set DCM_ETHUCY_ROOT); skipping";
    }
    auto specs = ParseSceneFile(BuiltinEthUcyScenes(), "ethucy.json");
    ASSERT_TRUE(specs.ok()) << specs.status();
    for (const SceneSpec& spec : *specs) {
      auto scene = LoadScene(spec, DataRoot());
      ASSERT_TRUE(scene.ok()) << scene.status();
      scenes_[spec.name] = std::move(*scene);
    }
  }
  std::map<std::string, SceneData> scenes_;
};

struct ExpectedCounts {
  const char* scene;
  int64_t pedestrians, frames, windows, samples;
};

// The table "Counts with the paper's protocol" of the data README.
constexpr ExpectedCounts kReadme[] = {
    {"eth", 360, 1448, 987, 3180},       {"hotel", 390, 1168, 523, 1512},
    {"zara1", 148, 866, 720, 2518},      {"zara2", 204, 1051, 1002, 6117},
    {"students3", 434, 541, 524, 10463},
};

TEST_F(RealDataTest, CountsMatchTheDataReadme) {
  for (const ExpectedCounts& want : kReadme) {
    SCOPED_TRACE(want.scene);
    const SceneSummary s = Summarize(scenes_.at(want.scene), {}, {});
    EXPECT_EQ(s.pedestrians, want.pedestrians);
    EXPECT_EQ(s.annotated_frames, want.frames);
    EXPECT_EQ(s.windows, want.windows);
    EXPECT_EQ(s.samples, want.samples);
    // Every split has windows and none is larger than its share of frames.
    EXPECT_GT(s.split_windows[0], s.split_windows[2]);
    EXPECT_GT(s.split_windows[2], s.split_windows[1]);
    EXPECT_GT(s.split_windows[1], 0);
    EXPECT_EQ(s.split_windows[0] + s.split_windows[1] + s.split_windows[2] +
                  s.crossing_windows,
              s.windows);
  }
}

// The leak docs/training.md reports: validation and test pedestrians who also
// have training windows, and what --disjoint-splits removes (the trainer's
// loader logs the same removed samples: 48 / 0 / 69 / 760 / 1,115).
TEST_F(RealDataTest, DisjointSplitsRemoveThePedestriansSharedWithTraining) {
  struct Shared {
    const char* scene;
    int64_t val_in_train, test_in_train, removed_samples;
  };
  constexpr Shared kShared[] = {{"eth", 1, 0, 48},
                                {"hotel", 0, 0, 0},
                                {"zara1", 5, 0, 69},
                                {"zara2", 5, 4, 760},
                                {"students3", 14, 2, 1115}};
  SplitOptions disjoint;
  disjoint.disjoint_agents = true;
  for (const Shared& want : kShared) {
    SCOPED_TRACE(want.scene);
    const SceneSummary plain = Summarize(scenes_.at(want.scene), {}, {});
    const SceneSummary split = Summarize(scenes_.at(want.scene), {}, disjoint);
    EXPECT_EQ(plain.split_agents.val_in_train, want.val_in_train);
    EXPECT_EQ(plain.split_agents.test_in_train, want.test_in_train);
    EXPECT_EQ(plain.split_samples[0] - split.split_samples[0],
              want.removed_samples);
    EXPECT_EQ(split.split_agents.val_in_train, 0);
    EXPECT_EQ(split.split_agents.test_in_train, 0);
    EXPECT_EQ(split.split_samples[1], plain.split_samples[1]);
    EXPECT_EQ(split.split_samples[2], plain.split_samples[2]);
  }
}

TEST_F(RealDataTest, ProjectedTracksLandOnTheWalkableMasks) {
  // The README's verified figures: 97.5% / 97.2% (eth / hotel, with the
  // row/column swap; 39% / 54% without) and 99.9% / 90.0% / 99.6% for UCY
  // with y up (42% / 54% / 97% with y down).
  const std::map<std::string, double> at_least = {{"eth", 0.975},
                                                  {"hotel", 0.97},
                                                  {"zara1", 0.998},
                                                  {"zara2", 0.895},
                                                  {"students3", 0.995}};
  for (const auto& [name, floor] : at_least) {
    auto f = OnMaskFraction(scenes_.at(name),
                            DataRoot() + "/" + name + "/walkable.png", 1);
    ASSERT_TRUE(f.ok()) << f.status();
    EXPECT_GE(*f, floor) << name;
  }
}

TEST_F(RealDataTest, MetresAndPixelsAgreeThroughTheHomography) {
  for (const auto& [name, scene] : scenes_) {
    for (const Track& t : scene.tracks) {
      for (const auto& [frame, p] : t.pixel) {
        const Point2 back = scene.homography.WorldToPixel(t.world.at(frame));
        ASSERT_NEAR(back.x, p.x, 1e-6) << name;
        ASSERT_NEAR(back.y, p.y, 1e-6) << name;
      }
    }
  }
  // The UCY scaling of the Social GAN files: X = 0.02104651 col.
  const Track& t = scenes_.at("zara1").tracks.front();
  const auto& [frame, p] = *t.pixel.begin();
  EXPECT_NEAR(t.world.at(frame).x, 0.02104651 * p.x, 1e-9);
}

TEST_F(RealDataTest, SganFilesAgreeWithTheRawUcyAnnotations) {
  // A second reading: the Social GAN text files (metres) of the UCY scenes,
  // through the same homography, give the same pixels for every raw
  // (frame, agent). They also hold a few samples the raw rule does not make
  // (frames rounded outside a spline's first/last control point), so only
  // the shared ones are compared.
  const std::string sgan_file =
      testing::SourceDir() + "/trainer/scenes/ethucy_sgan.json";
  auto specs = ReadSceneFile(sgan_file);
  ASSERT_TRUE(specs.ok()) << specs.status();
  for (const SceneSpec& spec : *specs) {
    if (spec.name != "zara1" && spec.name != "zara2" &&
        spec.name != "students3")
      continue;
    SCOPED_TRACE(spec.name);
    auto sgan = LoadScene(spec, DataRoot());
    ASSERT_TRUE(sgan.ok()) << sgan.status();
    const SceneData& raw = scenes_.at(spec.name);
    ASSERT_EQ(sgan->tracks.size(), raw.tracks.size());
    int64_t shared = 0;
    double worst = 0;
    for (size_t i = 0; i < raw.tracks.size(); ++i) {
      ASSERT_EQ(sgan->tracks[i].agent, raw.tracks[i].agent);
      for (const auto& [frame, p] : raw.tracks[i].pixel) {
        auto it = sgan->tracks[i].pixel.find(frame);
        if (it == sgan->tracks[i].pixel.end()) continue;
        ++shared;
        worst = std::max(worst, Distance(it->second, p));
      }
    }
    // Every raw sample has a Social GAN twin, equal to their 10 digits.
    EXPECT_EQ(shared, raw.NumAnnotations());
    EXPECT_LT(worst, 0.01) << "pixels";
  }
}

// The leave-one-scene-out layout (DCM_ETHUCY_LOO_ROOT, default: beside the
// paper protocol's data), with the paper protocol's data as the image root.
LooSource LooRealSource() {
  LooSource source;
  source.data_root = testing::EnvOr("DCM_ETHUCY_LOO_ROOT",
                                    (DataRoot() + "/../ethucy_loo").c_str());
  source.image_root = DataRoot();
  return source;
}

// The five test scenes, loaded once for the suite.
class LooRealDataTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!std::filesystem::exists(LooRealSource().data_root + "/eth/test") ||
        !std::filesystem::exists(DataRoot() + "/eth/H.txt")) {
      return;
    }
    scenes_ = new std::map<std::string, LooScene>;
    for (const char* name : {"eth", "hotel", "univ", "zara1", "zara2"}) {
      auto scene = LoadLooScene(LooRealSource(), name);
      ASSERT_TRUE(scene.ok()) << scene.status();
      (*scenes_)[name] = std::move(*scene);
    }
  }
  static void TearDownTestSuite() {
    delete scenes_;
    scenes_ = nullptr;
  }
  void SetUp() override {
    if (scenes_ == nullptr) {
      GTEST_SKIP() << "leave-one-scene-out data not found at "
                   << LooRealSource().data_root
                   << " (set DCM_ETHUCY_LOO_ROOT) or images at " << DataRoot()
                   << "; skipping";
    }
  }
  static std::map<std::string, LooScene>* scenes_;
};
std::map<std::string, LooScene>* LooRealDataTest::scenes_ = nullptr;

// The table "Counts (verified by an independent reading)" of
// ../shared/data/ethucy_loo/README.md.
struct LooExpected {
  const char* scene;
  Split split;
  int64_t files, lines, sequences, samples;
};
constexpr LooExpected kLooReadme[] = {
    {"eth", Split::kTrain, 7, 56842, 2785, 29809},
    {"eth", Split::kVal, 7, 12094, 660, 5349},
    {"eth", Split::kTest, 1, 5492, 70, 181},
    {"hotel", Split::kTrain, 7, 55562, 2594, 29152},
    {"hotel", Split::kVal, 7, 12323, 621, 5136},
    {"hotel", Split::kTest, 1, 6543, 301, 1053},
    {"univ", Split::kTrain, 6, 26514, 2076, 9231},
    {"univ", Split::kVal, 6, 8148, 530, 2708},
    {"univ", Split::kTest, 2, 39766, 947, 24334},
    {"zara1", Split::kTrain, 7, 56201, 2322, 28010},
    {"zara1", Split::kVal, 7, 13074, 605, 5118},
    {"zara1", Split::kTest, 1, 5153, 602, 2253},
    {"zara2", Split::kTrain, 7, 52887, 2112, 25507},
    {"zara2", Split::kVal, 7, 11819, 501, 4173},
    {"zara2", Split::kTest, 1, 9722, 921, 5833},
};

TEST_F(LooRealDataTest, CountsMatchTheDataReadme) {
  for (const LooExpected& want : kLooReadme) {
    SCOPED_TRACE(absl::StrCat(want.scene, " ", SplitName(want.split)));
    const std::vector<LooSplitCounts> rows =
        CountLooSplits(scenes_->at(want.scene), LooWindowOptions());
    const LooSplitCounts& got = rows.at(static_cast<int>(want.split));
    EXPECT_EQ(got.files, want.files);
    EXPECT_EQ(got.lines, want.lines);
    EXPECT_EQ(got.sequences, want.sequences);
    EXPECT_EQ(got.samples, want.samples);
  }
}

TEST_F(LooRealDataTest, ConstantVelocityMatchesTheDataReadme) {
  // "Constant velocity (single deterministic prediction, same samples as
  // above)", metres, on the rounded coordinates: to the README's 3 decimals.
  struct Expected {
    const char* scene;
    int64_t samples;
    double ade, fde;
  };
  constexpr Expected kCv[] = {{"eth", 181, 0.995, 2.234},
                              {"hotel", 1053, 0.323, 0.617},
                              {"univ", 24334, 0.524, 1.165},
                              {"zara1", 2253, 0.431, 0.960},
                              {"zara2", 5833, 0.326, 0.728}};
  std::vector<SceneData> tests;
  for (const Expected& e : kCv) tests.push_back(scenes_->at(e.scene).test);
  auto cv = MakeBaseline("cv");
  ASSERT_TRUE(cv.ok()) << cv.status();
  auto model = PredictInMetres(std::move(*cv));
  EvaluateOptions options;
  options.windows = LooWindowOptions();
  auto result = Evaluate(*model, tests, options);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->scenes.size(), 5u);
  for (size_t i = 0; i < 5; ++i) {
    SCOPED_TRACE(kCv[i].scene);
    EXPECT_EQ(result->scenes[i].metres.count, kCv[i].samples);
    EXPECT_NEAR(result->scenes[i].metres.ade, kCv[i].ade, 5e-4);
    EXPECT_NEAR(result->scenes[i].metres.fde, kCv[i].fde, 5e-4);
  }
  EXPECT_NEAR(result->average_metres.ade, 0.520, 5e-4);
  EXPECT_NEAR(result->average_metres.fde, 1.141, 5e-4);
}

TEST_F(LooRealDataTest, EveryRecordingLandsOnItsCamerasWalkableMask) {
  // The data README's check of the pixel conventions: with them 90-99.9% of
  // the raw annotations fall on walkable.png, with a wrong one (no row/column
  // swap for ETH/HOTEL, y down for UCY) 39-54% (zara1: 97%). Here every whole
  // recording (its _train and _val files), on its camera's mask; the
  // recordings without an image of their own (crowds_zara03 on zara1's,
  // students001 and uni_examples on students3's) included.
  std::set<std::string> checked;
  for (const auto& [name, scene] : *scenes_) {
    for (size_t i = 0; i < scene.training.size(); ++i) {
      const LooRecording& r = scene.training_recordings[i];
      if (!checked.insert(r.spec.name).second) continue;
      auto c = CheckLooRecording(scene.training[i], r, DataRoot());
      ASSERT_TRUE(c.ok()) << c.status();
      EXPECT_GE(c->on_walkable, 0.8) << r.spec.name;
      EXPECT_GE(c->inside_image, 0.97) << r.spec.name;
    }
  }
  EXPECT_EQ(checked.size(), 8u);
}

TEST_F(LooRealDataTest, TestScenesMapThroughTheirCamerasReferenceImage) {
  // univ's test files are the students camera, zara1/zara2 the zara camera:
  // MapEncoder_R reads that camera's reference image, in whose pixels the
  // windows are.
  const std::map<std::string, std::string> image = {
      {"eth", "eth/reference.png"},
      {"hotel", "hotel/reference.png"},
      {"univ", "students3/reference.png"},
      {"zara1", "zara1/reference.png"},
      {"zara2", "zara2/reference.png"}};
  for (const auto& [name, png] : image) {
    const LooScene& scene = scenes_->at(name);
    EXPECT_EQ(
        std::filesystem::path(scene.test.spec.reference_image),
        std::filesystem::absolute(DataRoot() + "/" + png).lexically_normal())
        << name;
    // Pixels and metres agree through the camera's transform.
    for (const Track& t : scene.test.tracks) {
      for (const auto& [frame, p] : t.pixel) {
        const Point2 back = scene.test.homography.PixelToWorld(p);
        ASSERT_NEAR(back.x, t.world.at(frame).x, 1e-9) << name;
        ASSERT_NEAR(back.y, t.world.at(frame).y, 1e-9) << name;
      }
    }
  }
  EXPECT_TRUE(scenes_->at("eth").TrainingRecordingsOfTestCamera().empty());
  EXPECT_EQ(scenes_->at("univ").TrainingRecordingsOfTestCamera(),
            std::vector<std::string>{"uni_examples"});
}

}  // namespace
}  // namespace dcm::trainer
