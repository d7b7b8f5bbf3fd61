// PredictWindows against the trainer's own prediction, the noise rule,
// mixed-scene batches, image encoding. All through a published store.
#include "serving/engine.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>

#include "gtest/gtest.h"
#include "predictor/sample_selection.h"
#include "serving/model_manager.h"
#include "serving/test_util.h"
#include "trainer/publish.h"

namespace dcm::serving {
namespace {

using testing::TempDir;

::testing::Environment* const kTorchEnv =
    ::testing::AddGlobalTestEnvironment(new testing::TorchThreadsEnvironment);

class EngineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_dir_ = tmp_.path() + "/model";
    root_ = tmp_.path() + "/store";
    testing::SaveTinyModel(model_dir_, 7);
    ASSERT_TRUE(trainer::PublishModel(model_dir_, root_, {}).ok());
    auto m = ModelManager::Create(
        {.store_root = root_, .use_inotify = false, .poll_interval = absl::ZeroDuration()});
    ASSERT_TRUE(m.ok()) << m.status();
    manager_ = *std::move(m);
    ASSERT_TRUE(manager_->Start().ok());
  }

  std::shared_ptr<const Servable> Get(const std::string& scene) {
    auto s = manager_->Acquire(scene);
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? *s : nullptr;
  }

  TempDir tmp_;
  std::string model_dir_, root_;
  std::unique_ptr<ModelManager> manager_;
};

void ExpectNear(const WindowSamples& a, const WindowSamples& b, double tol) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) {
    ASSERT_EQ(a[k].size(), b[k].size());
    for (size_t i = 0; i < a[k].size(); ++i) {
      ASSERT_EQ(a[k][i].size(), b[k][i].size());
      for (size_t t = 0; t < a[k][i].size(); ++t) {
        EXPECT_NEAR(a[k][i][t].x, b[k][i][t].x, tol) << k << " " << i << " " << t;
        EXPECT_NEAR(a[k][i][t].y, b[k][i][t].y, tol) << k << " " << i << " " << t;
      }
    }
  }
}

TEST_F(EngineTest, EqualsTrainerPredictForTheSameNoise) {
  const auto alpha = Get("alpha");
  ASSERT_NE(alpha, nullptr);
  const predictor::ModelConfig config = testing::TinyConfig();
  const int k = 3, agents = 3;
  WindowInput in{.servable = alpha,
                 .observed = testing::Tracks(agents, config.obs_len, 20, 15),
                 .num_samples = k,
                 .seed = 42};
  const WindowInput* ptr = &in;
  auto got = PredictWindows(absl::MakeConstSpan(&ptr, 1));
  ASSERT_TRUE(got.ok()) << got.status();

  // The trainer's side: the same checkpoint loaded by DeepContextModel.
  std::vector<predictor::MapSize> sizes;
  for (const auto& s : testing::TestScenes()) sizes.push_back({s.height, s.width});
  auto model = predictor::DeepContextModel::Create(config, sizes);
  ASSERT_TRUE(model.ok());
  ASSERT_TRUE((*model)->Load(model_dir_).ok());
  (*model)->train(false);
  const int o = config.obs_len;
  torch::Tensor abs = torch::zeros({o, agents, 2});
  for (int a = 0; a < agents; ++a)
    for (int t = 0; t < o; ++t) {
      abs[t][a][0] = static_cast<float>(in.observed[a][t].x);
      abs[t][a][1] = static_cast<float>(in.observed[a][t].y);
    }
  predictor::TrajectoryBatch batch;
  batch.obs_abs = abs;
  batch.obs_rel = torch::zeros_like(abs);
  batch.obs_rel.slice(0, 1) = abs.slice(0, 1) - abs.slice(0, 0, o - 1);
  batch.scene = torch::zeros({agents}, torch::kInt64);  // alpha = scene 0
  batch.scale = torch::full({agents}, 12.0f);
  batch.seq_start_end = torch::tensor({{0, agents}}, torch::kInt64);
  const torch::Tensor noise = torch::randn(
      {k, 1, config.noise_dim}, at::detail::createCPUGenerator(42), torch::kFloat);
  auto want = (*model)->Predict(batch, k, c10::nullopt, noise);
  ASSERT_TRUE(want.ok()) << want.status();
  WindowSamples expected(k, std::vector<std::vector<Point2>>(
                                agents, std::vector<Point2>(config.pred_len)));
  for (int s = 0; s < k; ++s)
    for (int a = 0; a < agents; ++a)
      for (int t = 0; t < config.pred_len; ++t)
        expected[s][a][t] = {(*want)[s][t][a][0].item<double>(),
                             (*want)[s][t][a][1].item<double>()};
  ExpectNear((*got)[0], expected, 1e-5);

  // Another seed gives another prediction (the check can fail).
  in.seed = 43;
  auto other = PredictWindows(absl::MakeConstSpan(&ptr, 1));
  ASSERT_TRUE(other.ok());
  EXPECT_GT(std::abs((*other)[0][0][0].back().x - expected[0][0].back().x) +
                std::abs((*other)[0][0][0].back().y - expected[0][0].back().y),
            1e-3);
}

TEST_F(EngineTest, MixedSceneBatchEqualsSeparateCalls) {
  const auto alpha = Get("alpha"), beta = Get("beta");
  ASSERT_NE(alpha, nullptr);
  ASSERT_NE(beta, nullptr);
  const int o = alpha->obs_len;
  std::vector<WindowInput> inputs = {
      {alpha, testing::Tracks(2, o, 10, 10), 4, 5},
      {beta, testing::Tracks(3, o, 30, 20), 4, 9},
      {alpha, testing::Tracks(1, o, 50, 40), 4, 11}};
  std::vector<const WindowInput*> ptrs;
  for (const auto& in : inputs) ptrs.push_back(&in);
  auto together = PredictWindows(ptrs);
  ASSERT_TRUE(together.ok()) << together.status();
  ASSERT_EQ(together->size(), 3u);
  for (size_t w = 0; w < inputs.size(); ++w) {
    auto alone = PredictWindows(absl::MakeConstSpan(&ptrs[w], 1));
    ASSERT_TRUE(alone.ok());
    ASSERT_EQ((*alone)[0].size(), 4u);
    ASSERT_EQ((*alone)[0][0].size(), inputs[w].observed.size());
    ExpectNear((*together)[w], (*alone)[0], 1e-4);
  }
}

TEST_F(EngineTest, SeedZeroDrawsFreshNoiseAndBadInputIsRefused) {
  const auto alpha = Get("alpha");
  ASSERT_NE(alpha, nullptr);
  WindowInput in{alpha, testing::Tracks(1, alpha->obs_len, 20, 20), 1, 0};
  const WindowInput* ptr = &in;
  auto a = PredictWindows(absl::MakeConstSpan(&ptr, 1));
  auto b = PredictWindows(absl::MakeConstSpan(&ptr, 1));
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NE((*a)[0][0][0].back().x, (*b)[0][0][0].back().x);

  in.observed[0].pop_back();
  EXPECT_EQ(PredictWindows(absl::MakeConstSpan(&ptr, 1)).status().code(),
            absl::StatusCode::kInvalidArgument);
  in.observed = testing::Tracks(1, alpha->obs_len, 20, 20);
  in.observed[0][3].x = std::nan("");
  EXPECT_EQ(PredictWindows(absl::MakeConstSpan(&ptr, 1)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// walkable_candidates M > K: the K of each agent are what SelectOnGround
// keeps of the M samples a plain M-sample call returns, on the ground the
// trainer's DeepContextModel decodes from the same map.
TEST_F(EngineTest, WalkableCandidatesKeepWhatSelectOnGroundKeepsOfTheDraws) {
  const auto alpha = Get("alpha");
  ASSERT_NE(alpha, nullptr);
  const predictor::ModelConfig config = testing::TinyConfig();
  const int k = 3, m = 16, agents = 4;
  const auto tracks = testing::Tracks(agents, config.obs_len, 20, 15);
  WindowInput all{alpha, tracks, m, 42};
  WindowInput kept{alpha, tracks, k, 42, m};
  const WindowInput* ptr_all = &all;
  const WindowInput* ptr_kept = &kept;
  const int64_t map_bytes = alpha->map->bytes();
  auto candidates = PredictWindows(absl::MakeConstSpan(&ptr_all, 1));
  auto got = PredictWindows(absl::MakeConstSpan(&ptr_kept, 1));
  ASSERT_TRUE(candidates.ok()) << candidates.status();
  ASSERT_TRUE(got.ok()) << got.status();
  ASSERT_EQ((*got)[0].size(), static_cast<size_t>(k));

  auto ground = WalkableGround(*alpha->map, *alpha->weights);
  ASSERT_TRUE(ground.ok()) << ground.status();
  EXPECT_EQ(alpha->map->bytes(), map_bytes + 64 * 80);  // one byte per pixel
  // The trainer's decoding of the same checkpoint's map gives this ground.
  std::vector<predictor::MapSize> sizes;
  for (const auto& s : testing::TestScenes()) sizes.push_back({s.height, s.width});
  auto model = predictor::DeepContextModel::Create(config, sizes);
  ASSERT_TRUE(model.ok());
  ASSERT_TRUE((*model)->Load(model_dir_).ok());
  auto scores = (*model)->DecodeLabels(0);  // alpha = scene 0
  ASSERT_TRUE(scores.ok()) << scores.status();
  const torch::Tensor off = (*scores)[0].lt(0).to(torch::kUInt8).contiguous();
  ASSERT_EQ((*ground)->off.size(), static_cast<size_t>(off.numel()));
  EXPECT_TRUE(std::equal((*ground)->off.begin(), (*ground)->off.end(),
                         off.data_ptr<uint8_t>()));

  int off_first = 0, off_kept = 0;
  for (int a = 0; a < agents; ++a) {
    std::vector<predictor::Trajectory> agent;
    for (const auto& sample : (*candidates)[0]) agent.push_back(sample[a]);
    auto order = predictor::SelectOnGround(**ground, agent, k,
                                           config.mode_first_sample);
    ASSERT_TRUE(order.ok()) << order.status();
    for (int i = 0; i < k; ++i) {
      EXPECT_EQ((*got)[0][i][a], agent[(*order)[i]]) << "agent " << a;
      off_kept += *predictor::CountOffGround(**ground, (*got)[0][i][a]);
      off_first += *predictor::CountOffGround(**ground, agent[i]);
    }
  }
  EXPECT_LT(off_kept, off_first);

  kept.walkable_candidates = -1;
  EXPECT_EQ(PredictWindows(absl::MakeConstSpan(&ptr_kept, 1)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(EngineTest, WalkableGroundNeedsWeightsTrainedWithLabels) {
  predictor::ModelConfig config = testing::TinyConfig();
  config.use_labels = false;
  const std::string dir = tmp_.path() + "/no_labels";
  testing::SaveTinyModel(dir, 3, config);
  auto weights = LoadWeights(dir, config, 1);
  ASSERT_TRUE(weights.ok()) << weights.status();
  auto map = LoadMap(dir + "/maps/0/map.pt", **weights, 64, 80);
  ASSERT_TRUE(map.ok()) << map.status();
  const absl::StatusOr<const predictor::GroundImage*> ground =
      WalkableGround(**map, **weights);
  EXPECT_EQ(ground.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(ground.status().message().find("use_labels"), std::string::npos)
      << ground.status();
}

TEST_F(EngineTest, EncodesAnImageAtItsResolution) {
  const auto alpha = Get("alpha");
  ASSERT_NE(alpha, nullptr);
  const int64_t h = 40, w = 56;
  std::vector<float> rgb(3 * h * w);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = (i % 17) / 16.0f;
  const std::string file = tmp_.path() + "/encoded.pt";
  auto shape = EncodeImageToMapFile(*alpha->weights, rgb, h, w, file);
  ASSERT_TRUE(shape.ok()) << shape.status();
  EXPECT_EQ((*shape)[0], testing::TinyConfig().map_features);
  EXPECT_EQ((*shape)[1], h);
  EXPECT_EQ((*shape)[2], w);
  auto map = LoadMap(file, *alpha->weights, h, w);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ((*map)->bytes(), 4 * (*shape)[0] * h * w);
  EXPECT_EQ(LoadMap(file, *alpha->weights, h + 1, w).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodeImageToMapFile(*alpha->weights, rgb, 20, 20, file).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dcm::serving
