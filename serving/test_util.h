// Helpers of serving_test: tiny models saved in the trainer's best-dir
// layout and published into a temporary store, as dcm-train does.
#ifndef DCM_SERVING_TEST_UTIL_H_
#define DCM_SERVING_TEST_UTIL_H_

#include <torch/torch.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/file.h"
#include "gtest/gtest.h"
#include "predictor/deep_context_model.h"
#include "predictor/model_config.h"
#include "store/store.h"
#include "trainer/publish.h"

namespace dcm::serving::testing {

namespace fs = std::filesystem;

struct TestScene {
  std::string name;
  int64_t height;
  int64_t width;
  double scale;
};

inline const std::vector<TestScene>& TestScenes() {
  static const std::vector<TestScene> scenes = {{"alpha", 64, 80, 12.0},
                                                {"beta", 64, 64, 9.0}};
  return scenes;
}

inline predictor::ModelConfig TinyConfig() {
  predictor::ModelConfig c;
  c.resnet_base_width = 8;
  c.pool_hidden = 64;
  c.mlp_dim = 32;
  return c;
}

// A fresh temporary directory, removed by the destructor.
class TempDir {
 public:
  TempDir() {
    std::string tmpl =
        (fs::temp_directory_path() / "dcm_serving_test_XXXXXX").string();
    path_ = mkdtemp(tmpl.data());
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// Builds a model with `seed` and saves it to `dir` as Train()'s best dir
// (networks, maps/<i>/map.pt, model.json with world_from_pixel for alpha).
inline std::unique_ptr<predictor::DeepContextModel> SaveTinyModel(
    const std::string& dir, uint64_t seed,
    predictor::ModelConfig config = TinyConfig()) {
  torch::manual_seed(seed);
  std::vector<predictor::MapSize> sizes;
  nlohmann::json j;
  j["config"] = predictor::ModelConfigToJson(config);
  j["scenes"] = nlohmann::json::array();
  for (const TestScene& s : TestScenes()) {
    sizes.push_back({s.height, s.width});
    nlohmann::json e = {{"name", s.name},
                        {"height", s.height},
                        {"width", s.width},
                        {"scale", s.scale}};
    if (s.name == "alpha")
      e["world_from_pixel"] = {0.05, 0, 1, 0, 0.05, 2, 0, 0, 1};
    j["scenes"].push_back(e);
  }
  auto model = predictor::DeepContextModel::Create(config, sizes);
  EXPECT_TRUE(model.ok()) << model.status();
  {
    // Away from the residual decoder's constant-velocity start (a zero
    // output layer), so predictions depend on the weights, noise and maps.
    torch::NoGradGuard no_grad;
    for (auto& p : (*model)->generator()->named_parameters()) {
      if (p.key().rfind("hidden2pos.", 0) == 0) p.value().normal_(0, 0.1);
    }
  }
  EXPECT_TRUE((*model)->Save(dir).ok());
  std::ofstream(dir + "/model.json") << j.dump(2) << "\n";
  (*model)->train(false);
  return *std::move(model);
}

// Publishes the weights of the model in `dir` (as PublishModel does, but
// no maps). Returns the version.
inline int64_t PublishWeightsOnly(const std::string& dir,
                                  const std::string& root) {
  auto store = store::CheckpointStore::Create(
      {.root = root, .create_if_missing = true});
  EXPECT_TRUE(store.ok());
  const nlohmann::json model =
      nlohmann::json::parse(*ReadFileToString(dir + "/model.json"));
  auto writer = (*store)->BeginVersion(store::Kind::kWeights);
  EXPECT_TRUE(writer.ok());
  for (const char* f : {"generator.pt", "discriminator.pt", "map_auxiliary.pt",
                        "model.json"}) {
    if (fs::exists(dir + "/" + f))
      fs::copy_file(dir + "/" + f, (*writer)->dir() + "/" + f);
  }
  auto v = (*writer)->Commit(
      {{"model_config", model["config"]}, {"scenes", model["scenes"]}});
  EXPECT_TRUE(v.ok()) << v.status();
  return v.ok() ? *v : 0;
}

// Publishes map `index` of the model in `dir` as a map version for weights
// `weights_version`, with the scene metadata of model.json (or `scene`).
inline int64_t PublishMap(const std::string& dir, const std::string& root,
                          int index, int64_t weights_version,
                          nlohmann::json scene = nullptr,
                          const std::string& map_file = "") {
  auto store = store::CheckpointStore::Create({.root = root});
  EXPECT_TRUE(store.ok());
  const nlohmann::json model =
      nlohmann::json::parse(*ReadFileToString(dir + "/model.json"));
  if (scene.is_null()) scene = model["scenes"][index];
  auto writer = (*store)->BeginVersion(store::Kind::kMap,
                                       scene["name"].get<std::string>());
  EXPECT_TRUE(writer.ok());
  fs::copy_file(map_file.empty()
                    ? dir + "/maps/" + std::to_string(index) + "/map.pt"
                    : map_file,
                (*writer)->dir() + "/map.pt");
  auto v = (*writer)->Commit({{"scene", scene},
                              {"weights_version", weights_version},
                              {"model_config", model["config"]}});
  EXPECT_TRUE(v.ok()) << v.status();
  return v.ok() ? *v : 0;
}

// Writes a map tensor [f, h, w] of zeros in the map format.
inline void WriteMapFile(const std::string& file, int64_t f, int64_t h,
                         int64_t w) {
  torch::serialize::OutputArchive archive;
  archive.write("map", torch::zeros({f, h, w}), /*is_buffer=*/true);
  archive.save_to(file);
}

// A walk of obs_len points per agent inside the scene.
inline std::vector<std::vector<Point2>> Tracks(int agents, int obs_len,
                                               double x0, double y0) {
  std::vector<std::vector<Point2>> out;
  for (int a = 0; a < agents; ++a) {
    std::vector<Point2> t;
    for (int i = 0; i < obs_len; ++i)
      t.push_back({x0 + 1.5 * i + 4 * a, y0 + 0.7 * i - 3 * a + 0.1 * i * i});
    out.push_back(t);
  }
  return out;
}

// Sets LibTorch to 1 thread for the whole test binary.
class TorchThreadsEnvironment : public ::testing::Environment {
 public:
  void SetUp() override { at::set_num_threads(1); }
};

}  // namespace dcm::serving::testing

#endif  // DCM_SERVING_TEST_UTIL_H_
