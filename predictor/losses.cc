#include "predictor/losses.h"

#include <algorithm>
#include <vector>

namespace dcm::predictor {
namespace {

torch::Tensor Bce(const torch::Tensor& logits, double target) {
  return torch::binary_cross_entropy_with_logits(
      logits, torch::full_like(logits, target));
}

// Error per (sample, agent): [..., P, B, 2] -> [..., B]. Squared
// displacement errors summed over time, or (ade) the mean over time of the
// position errors' lengths.
torch::Tensor PerAgentError(const torch::Tensor& pred_rel,
                            const torch::Tensor& gt_rel,
                            const torch::Tensor& scale, bool in_pixels,
                            bool ade) {
  torch::Tensor diff = pred_rel - gt_rel;
  if (!in_pixels) diff = diff / scale.to(diff.scalar_type()).view({-1, 1});
  if (ade) {
    // Position errors (cumulative over time, dim -3); the tiny epsilon
    // keeps the gradient of the length finite at zero error.
    const torch::Tensor pos = diff.cumsum(-3);
    return (pos.pow(2).sum(-1) + 1e-12).sqrt().mean(-2);
  }
  // Sum over x, y and then over time.
  return diff.pow(2).sum(-1).sum(-2);
}

torch::Tensor OrZero(const torch::Tensor& t) {
  return t.defined() ? t : torch::zeros({});
}

}  // namespace

torch::Tensor GeneratorAdversarialLoss(const torch::Tensor& fake_logits,
                                       const ModelConfig& config) {
  return Bce(fake_logits, config.g_target_label);
}

torch::Tensor DiscriminatorLoss(const torch::Tensor& real_logits,
                                const torch::Tensor& fake_logits,
                                const ModelConfig& config) {
  return Bce(real_logits, config.d_real_label) +
         Bce(fake_logits, config.d_fake_label);
}

torch::Tensor TrajectoryL2Loss(const torch::Tensor& pred_rel,
                               const torch::Tensor& gt_rel,
                               const torch::Tensor& scale, bool in_pixels,
                               bool ade) {
  TORCH_CHECK(pred_rel.dim() == 3 && pred_rel.sizes() == gt_rel.sizes(),
              "TrajectoryL2Loss: pred_rel and gt_rel must both be [P, B, 2]");
  return PerAgentError(pred_rel, gt_rel, scale, in_pixels, ade).mean();
}

torch::Tensor VarietyL2Loss(const torch::Tensor& pred_rel_k,
                            const torch::Tensor& gt_rel,
                            const torch::Tensor& scale,
                            const torch::Tensor& seq_start_end, bool in_pixels,
                            bool per_window, bool ade, double mean_weight) {
  TORCH_CHECK(
      pred_rel_k.dim() == 4 && pred_rel_k[0].sizes() == gt_rel.sizes(),
      "VarietyL2Loss: pred_rel_k must be [K, P, B, 2] with gt_rel [P, B, 2]");
  const int64_t b = gt_rel.size(1);
  const torch::Tensor err =
      PerAgentError(pred_rel_k, gt_rel.unsqueeze(0), scale, in_pixels,
                    ade);  // [K, B]
  torch::Tensor best;
  if (!per_window) {
    best = std::get<0>(err.min(0)).mean();
  } else {
    const torch::Tensor n =
        seq_start_end.select(1, 1) - seq_start_end.select(1, 0);
    const torch::Tensor window = torch::arange(seq_start_end.size(0),
                                               torch::kLong)
                                     .repeat_interleave(n);
    const torch::Tensor per_win =
        torch::zeros({err.size(0), seq_start_end.size(0)}, err.options())
            .index_add(1, window, err);
    best = std::get<0>(per_win.min(0)).sum() / static_cast<double>(b);
  }
  return mean_weight > 0 ? best + mean_weight * err.mean() : best;
}

GeneratorLossTerms TotalGeneratorLoss(const ModelConfig& config,
                                      const AuxLosses& aux,
                                      const torch::Tensor& score,
                                      const torch::Tensor& traj) {
  GeneratorLossTerms t;
  t.score = OrZero(score);
  t.traj = OrZero(traj);
  t.image = config.use_maps ? OrZero(aux.image) : torch::zeros({});
  t.sparsity = config.use_maps ? OrZero(aux.sparsity) : torch::zeros({});
  t.labels = (config.use_maps && config.use_labels) ? OrZero(aux.labels)
                                                    : torch::zeros({});
  t.total = config.w_image * t.image + config.w_labels * t.labels +
            config.w_sparsity * t.sparsity + config.w_score * t.score +
            config.w_traj * t.traj;
  return t;
}

torch::Tensor OffWalkableLoss(const torch::Tensor& abs, const torch::Tensor& scene,
                              const std::vector<torch::Tensor>& density) {
  TORCH_CHECK(abs.dim() >= 2 && abs.size(-1) == 2, "abs must be [..., B, 2]");
  const int64_t agents = abs.size(-2);
  TORCH_CHECK(scene.dim() == 1 && scene.size(0) == agents, "scene must be [B]");
  // [B, R, 2]: every point of agent b in row b.
  const torch::Tensor points = abs.reshape({-1, agents, 2}).transpose(0, 1);
  torch::Tensor total = torch::zeros({}, abs.options());
  for (size_t s = 0; s < density.size(); ++s) {
    if (!density[s].defined()) continue;
    const torch::Tensor rows = (scene == static_cast<int64_t>(s)).nonzero().view(-1);
    if (rows.numel() == 0) continue;
    const torch::Tensor& d = density[s];  // [H, W]
    const double h = static_cast<double>(d.size(0)), w = static_cast<double>(d.size(1));
    const torch::Tensor p = points.index_select(0, rows).reshape({1, -1, 1, 2});
    // align_corners: -1 and 1 are the centres of the first and last pixels.
    const torch::Tensor grid = torch::stack(
        {p.select(-1, 0) * (2.0 / std::max(w - 1, 1.0)) - 1,
         p.select(-1, 1) * (2.0 / std::max(h - 1, 1.0)) - 1}, -1);
    const torch::Tensor v = torch::nn::functional::grid_sample(
        d.view({1, 1, d.size(0), d.size(1)}).to(abs.dtype()), grid,
        torch::nn::functional::GridSampleFuncOptions()
            .mode(torch::kBilinear)
            .padding_mode(torch::kZeros)
            .align_corners(true));
    total = total + v.sum();
  }
  return total / static_cast<double>(abs.numel() / 2);
}

}  // namespace dcm::predictor
