// Checks the loaders against the real ETH/UCY files: the per-scene counts of
// ../shared/data/ethucy/README.md, the coordinate conventions (tracks land on
// the walkable masks) and the Social GAN files as a second reading.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "tests/testing/paths.h"
#include "trainer/dataset.h"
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

// Fraction of a scene's pixel positions that fall on walkable.png == 1.
double WalkableFraction(const SceneData& scene, const std::string& mask_path) {
  const cv::Mat mask = cv::imread(mask_path, cv::IMREAD_GRAYSCALE);
  int64_t on = 0, all = 0;
  for (const Track& t : scene.tracks) {
    for (const auto& [frame, p] : t.pixel) {
      ++all;
      const int col = static_cast<int>(p.x), row = static_cast<int>(p.y);
      if (col >= 0 && row >= 0 && col < mask.cols && row < mask.rows &&
          mask.at<uint8_t>(row, col) == 1) {
        ++on;
      }
    }
  }
  return static_cast<double>(on) / static_cast<double>(all);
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
    const double f = WalkableFraction(
        scenes_.at(name), DataRoot() + "/" + name + "/walkable.png");
    EXPECT_GE(f, floor) << name;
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

}  // namespace
}  // namespace dcm::trainer
