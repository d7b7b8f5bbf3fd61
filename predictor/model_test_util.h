// Helpers shared by the LibTorch model tests (predictor_model_test).
#ifndef DCM_PREDICTOR_MODEL_TEST_UTIL_H_
#define DCM_PREDICTOR_MODEL_TEST_UTIL_H_

#include <torch/torch.h>

#include <cstdint>
#include <cstdlib>
#include <vector>

#include "gtest/gtest.h"
#include "predictor/context_maps.h"
#include "predictor/model_config.h"

namespace dcm::predictor::testing {

// Sets LibTorch's intra-op threads once per process: 1, or DCM_TORCH_THREADS
// if set. These tensors are tiny: 2 OpenMP threads were 2x slower on an idle
// 2-core machine and 25x slower while a colleague's compile held one core
// (OpenMP barriers spin); see docs/model.md.
class TorchThreadsEnvironment : public ::testing::Environment {
 public:
  void SetUp() override {
    const char* env = std::getenv("DCM_TORCH_THREADS");
    const int n = env != nullptr ? std::atoi(env) : 0;
    at::set_num_threads(n > 0 ? n : 1);
  }
};

// A small config that keeps the tests fast (ResNet width 8).
inline ModelConfig SmallConfig() {
  ModelConfig c;
  c.resnet_base_width = 8;
  c.aux_patches_per_scene = 2;
  c.pool_hidden = 64;
  return c;
}

// A residual-decoder generator starts with hidden2pos = 0 (constant
// velocity, no gradient into the rest of the network yet). Tests of gradient
// flow and noise use this to put it where training would take it.
template <typename Module>
void RandomizeOutputLayer(Module& generator, double std = 0.1) {
  torch::NoGradGuard no_grad;
  for (auto& p : generator->named_parameters()) {
    if (p.key().rfind("hidden2pos.", 0) == 0) p.value().normal_(0, std);
  }
}

// A batch of windows with the given agent counts: near-straight walks inside
// a width x height image (scene s of window w = w % num_scenes), scale 20
// pixels per unit (scene 1: 30). Deterministic for a given seed.
inline TrajectoryBatch MakeBatch(const std::vector<int64_t>& window_sizes,
                                 int obs_len, int pred_len,
                                 int64_t num_scenes = 2, uint64_t seed = 1,
                                 double width = 80, double height = 60) {
  auto gen = at::detail::createCPUGenerator(seed);
  int64_t b = 0;
  for (int64_t n : window_sizes) b += n;
  const int64_t t = obs_len + pred_len;
  torch::Tensor start = torch::rand({b, 2}, gen) *
                        torch::tensor({width, height}).to(torch::kFloat);
  torch::Tensor vel = (torch::rand({b, 2}, gen) - 0.5) * 6.0;
  torch::Tensor acc = (torch::rand({b, 2}, gen) - 0.5) * 0.3;
  torch::Tensor steps = torch::arange(t, torch::kFloat).view({t, 1, 1});
  torch::Tensor abs = start.unsqueeze(0) + steps * vel.unsqueeze(0) +
                      0.5 * steps * steps * acc.unsqueeze(0);  // [T, B, 2]
  torch::Tensor rel = torch::zeros_like(abs);
  rel.slice(0, 1) = abs.slice(0, 1) - abs.slice(0, 0, t - 1);
  TrajectoryBatch batch;
  batch.obs_abs = abs.slice(0, 0, obs_len).contiguous();
  batch.obs_rel = rel.slice(0, 0, obs_len).clone();
  batch.obs_rel[0].zero_();
  batch.pred_abs = abs.slice(0, obs_len).contiguous();
  batch.pred_rel = rel.slice(0, obs_len).contiguous();
  std::vector<int64_t> sse, scene;
  std::vector<float> scale;
  int64_t at = 0;
  for (size_t w = 0; w < window_sizes.size(); ++w) {
    sse.push_back(at);
    sse.push_back(at + window_sizes[w]);
    for (int64_t i = 0; i < window_sizes[w]; ++i) {
      scene.push_back(static_cast<int64_t>(w) % num_scenes);
      scale.push_back(scene.back() == 1 ? 30.f : 20.f);
    }
    at += window_sizes[w];
  }
  batch.seq_start_end =
      torch::tensor(sse, torch::kLong)
          .view({static_cast<int64_t>(window_sizes.size()), 2});
  batch.scene = torch::tensor(scene, torch::kLong);
  batch.scale = torch::tensor(scale, torch::kFloat);
  return batch;
}

// Returns a [H, W] bool mask of the pixels covered by size-p patches centred
// at `centres` [N, 2] (naive loop, for expectations).
inline torch::Tensor PatchMask(int64_t h, int64_t w,
                               const torch::Tensor& centres, int64_t p,
                               int64_t halo = 0) {
  torch::Tensor mask = torch::zeros({h, w}, torch::kBool);
  auto c = centres.to(torch::kDouble).contiguous();
  for (int64_t n = 0; n < c.size(0); ++n) {
    const int64_t cx =
        static_cast<int64_t>(std::floor(c[n][0].item<double>() + 0.5));
    const int64_t cy =
        static_cast<int64_t>(std::floor(c[n][1].item<double>() + 0.5));
    for (int64_t r = cy - p / 2 - halo; r < cy - p / 2 + p + halo; ++r) {
      for (int64_t q = cx - p / 2 - halo; q < cx - p / 2 + p + halo; ++q) {
        if (r >= 0 && r < h && q >= 0 && q < w) mask[r][q] = true;
      }
    }
  }
  return mask;
}

}  // namespace dcm::predictor::testing

#endif  // DCM_PREDICTOR_MODEL_TEST_UTIL_H_
