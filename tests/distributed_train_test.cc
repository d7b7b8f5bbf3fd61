// Data-parallel training end to end: `dcm-train train --world-size 2
// --spawn` (two processes of the real binary, c10d Gloo over 127.0.0.1) on
// two small synthetic scenes gives the model a single process gives with the
// same seed and data, within the tolerance docs/training.md states; a
// different seed does not.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "predictor/deep_context_model.h"
#include "predictor/model_config.h"
#include "tests/testing/command.h"

namespace dcm {
namespace {

// docs/training.md, "Several processes": after 2 epochs (20 steps) the
// parameters of the 2-rank and the 1-process run differ only by float
// summation order amplified by Adam (measured 1.2e-5 networks, 5.3e-6 maps,
// 3.7e-8 relative val ADE), about 10x (parameters) and 270x (ADE) inside
// these bounds; another seed is 1e4x outside. The runs use SGAN's decoder
// (--residual-decoder 0): the residual decoder starts with a zero output
// layer, and its first steps amplify summation-order differences much
// faster (measured: networks 0.041, maps 0.086, val ADE 1.8e-3 relative
// after 2 epochs, with epoch 1 equal to 4 digits), which would hide what
// this test is for, the equivalence of the two code paths.
constexpr double kParameterTolerance = 1e-4;
constexpr double kValAdeRelativeTolerance = 1e-5;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A trained model read back from `dir` (a run's state/model), with its
// per-name parameters.
struct Trained {
  std::map<std::string, torch::Tensor> networks;
  std::vector<torch::Tensor> maps;
  std::vector<double> val_ade;
};

Trained ReadRun(const std::string& run) {
  Trained t;
  const auto model_json = nlohmann::json::parse(ReadFile(run + "/best/model.json"));
  auto config = predictor::ModelConfigFromJson(model_json["config"]);
  EXPECT_TRUE(config.ok()) << config.status();
  std::vector<predictor::MapSize> sizes;
  for (const auto& s : model_json["scenes"]) {
    sizes.push_back({s["height"].get<int64_t>(), s["width"].get<int64_t>()});
  }
  auto model = predictor::DeepContextModel::Create(*config, sizes);
  EXPECT_TRUE(model.ok()) << model.status();
  const absl::Status loaded = (*model)->Load(run + "/state/model");
  EXPECT_TRUE(loaded.ok()) << loaded;
  for (const auto& [prefix, module] :
       std::vector<std::pair<std::string, torch::nn::Module*>>{
           {"generator.", (*model)->generator().get()},
           {"discriminator.", (*model)->discriminator().get()},
           {"auxiliary.", (*model)->auxiliary().get()}}) {
    for (const auto& p : module->named_parameters()) {
      t.networks[prefix + p.key()] = p.value().detach().clone();
    }
  }
  for (int64_t s = 0; s < (*model)->maps()->num_scenes(); ++s) {
    t.maps.push_back((*model)->maps()->map(s).detach().clone());
  }
  for (const auto& e : nlohmann::json::parse(ReadFile(run + "/history.json"))) {
    t.val_ade.push_back(e["val_ade"].get<double>());
  }
  return t;
}

// The largest absolute difference over all networks' parameters and over
// all maps.
std::pair<double, double> MaxDifference(const Trained& a, const Trained& b) {
  double networks = 0, maps = 0;
  EXPECT_EQ(a.networks.size(), b.networks.size());
  for (const auto& [name, p] : a.networks) {
    networks = std::max(
        networks, (p - b.networks.at(name)).abs().max().item<double>());
  }
  EXPECT_EQ(a.maps.size(), b.maps.size());
  for (size_t s = 0; s < a.maps.size(); ++s) {
    maps = std::max(maps, (a.maps[s] - b.maps[s]).abs().max().item<double>());
  }
  return {networks, maps};
}

double MaxRelativeValDifference(const Trained& a, const Trained& b) {
  EXPECT_EQ(a.val_ade.size(), b.val_ade.size());
  double worst = 0;
  for (size_t e = 0; e < std::min(a.val_ade.size(), b.val_ade.size()); ++e) {
    worst = std::max(worst, std::abs(a.val_ade[e] - b.val_ade[e]) / a.val_ade[e]);
  }
  return worst;
}

class DistributedTrainTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(
        (std::filesystem::temp_directory_path() /
         ("dcm_distributed_train_test." + std::to_string(::getpid())))
            .string());
    std::filesystem::remove_all(*dir_);
    std::filesystem::create_directories(*dir_);
    // Two scenes, so each of the two ranks owns one.
    for (const auto& [name, seed] :
         std::vector<std::pair<std::string, int>>{{"plaza_a", 3},
                                                  {"plaza_b", 4}}) {
      const auto r = testing::RunCommand(
          testing::BinaryPath("dcm-train") + " data synth --out " + *dir_ +
          "/data --name " + name + " --seed " + std::to_string(seed) +
          " --frames 400 --width 250 --height 190");
      ASSERT_EQ(r.exit_code, 0) << r.err;
    }
  }
  static void TearDownTestSuite() {
    std::filesystem::remove_all(*dir_);
    delete dir_;
  }

  // Trains with `extra` flags into <dir>/<name> and returns the run dir.
  static std::string Train(const std::string& name, int seed,
                           const std::string& extra) {
    const std::string out = *dir_ + "/" + name;
    const auto r = testing::RunCommand(
        testing::BinaryPath("dcm-train") + " train --data-root " + *dir_ +
        "/data --scene-file " + *dir_ +
        "/data/scenes.json --row ours --epochs 2 --batch-size 16 "
        "--resnet-width 8 --aux-patches 1 --best-of 1 --residual-decoder 0 --seed " +
        std::to_string(seed) + " --out " + out + " " + extra);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return out;
  }

  static std::string* dir_;
};
std::string* DistributedTrainTest::dir_ = nullptr;

TEST_F(DistributedTrainTest, TwoRanksMatchOneProcessWithinTheTolerance) {
  const Trained single = ReadRun(Train("single", 11, ""));
  const Trained pair = ReadRun(Train("pair", 11, "--world-size 2 --spawn"));
  const Trained other = ReadRun(Train("other_seed", 12, ""));
  ASSERT_EQ(single.maps.size(), 2u);
  ASSERT_EQ(single.val_ade.size(), 2u);

  const auto [networks, maps] = MaxDifference(single, pair);
  const double val = MaxRelativeValDifference(single, pair);
  std::printf("2 ranks vs 1 process: max |dparam| networks %.3g maps %.3g, "
              "val ADE relative %.3g\n",
              networks, maps, val);
  // Scene 1 belongs to rank 1: a map rank 0 did not gather would still be
  // its initialisation and differ by ~0.1.
  EXPECT_LE(networks, kParameterTolerance);
  EXPECT_LE(maps, kParameterTolerance);
  EXPECT_LE(val, kValAdeRelativeTolerance);

  // The tolerance is meaningful: another seed is far outside it.
  const auto [other_networks, other_maps] = MaxDifference(single, other);
  const double other_val = MaxRelativeValDifference(single, other);
  std::printf("other seed vs 1 process: networks %.3g maps %.3g val %.3g\n",
              other_networks, other_maps, other_val);
  EXPECT_GT(other_networks, 100 * kParameterTolerance);
  EXPECT_GT(other_maps, 100 * kParameterTolerance);
  EXPECT_GT(other_val, 100 * kValAdeRelativeTolerance);

  // Rank 0 went on to evaluate and write the results, as one process does.
  EXPECT_TRUE(std::filesystem::exists(*dir_ + "/pair/results.json"));
}

}  // namespace
}  // namespace dcm
