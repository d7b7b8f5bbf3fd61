// Losses of the generator and the discriminator (paper III.F, SGAN section 8).
// All return scalar tensors. P = pred_len, B = agents, K = samples.
#ifndef DCM_PREDICTOR_LOSSES_H_
#define DCM_PREDICTOR_LOSSES_H_

#include <torch/torch.h>

#include <vector>

#include "predictor/map_auxiliary.h"
#include "predictor/model_config.h"

namespace dcm::predictor {

// L_score for G: mean BCE-with-logits of fake_logits [B] against
// config.g_target_label (1).
torch::Tensor GeneratorAdversarialLoss(const torch::Tensor& fake_logits,
                                       const ModelConfig& config = {});

// D loss: BCE(real_logits [B], d_real_label = 0.9, one-sided smoothing) +
// BCE(fake_logits [B], d_fake_label = 0), each a mean over agents.
torch::Tensor DiscriminatorLoss(const torch::Tensor& real_logits,
                                const torch::Tensor& fake_logits,
                                const ModelConfig& config = {});

// L_traj: per agent sum over time of ||pred_rel - gt_rel||^2 (both [P, B, 2]
// pixels), averaged over agents. With in_pixels = false both are divided by
// scale [B] first (normalised units). On relative displacements (as SGAN).
// With ade = true instead per agent the mean over time of the Euclidean
// distance between the absolute positions (both trajectories start at the
// same last observed position, so position error t = sum of the
// displacement errors up to t): the ADE. Its gradient at zero error is 0.
torch::Tensor TrajectoryL2Loss(const torch::Tensor& pred_rel,
                               const torch::Tensor& gt_rel,
                               const torch::Tensor& scale,
                               bool in_pixels = true, bool ade = false);

// Best-of-k L_traj (SGAN's variety loss): pred_rel_k [K, P, B, 2]; for each
// window the sample with the smallest summed per-agent error is kept (min per
// WINDOW, as SGAN; per_window = false takes it per agent); the minima are
// summed and divided by B. With K = 1 equals TrajectoryL2Loss. `ade` as
// there. mean_weight > 0 adds mean_weight x the mean over the K samples and
// the B agents of the per-agent error (every sample's plain L_traj).
torch::Tensor VarietyL2Loss(const torch::Tensor& pred_rel_k,
                            const torch::Tensor& gt_rel,
                            const torch::Tensor& scale,
                            const torch::Tensor& seq_start_end,
                            bool in_pixels = true, bool per_window = true,
                            bool ade = false, double mean_weight = 0.0);

// The off-walkable loss: the mean over all points of the density of each
// point's scene at the point (bilinear; 0 outside the image, where the
// labels say nothing); the densities are maps::OffWalkableDensity images
// [H, W] in the scene's map pixels. Arguments:
// abs [..., B, 2] absolute pixel positions (x = column, y = row), e.g. the
// K samples' [K, P, B, 2]; scene [B] int64 indices into `density` (an
// undefined density contributes 0). Differentiable in abs.
torch::Tensor OffWalkableLoss(const torch::Tensor& abs, const torch::Tensor& scene,
                              const std::vector<torch::Tensor>& density);

// The weighted terms of L_G and their sum (for logging: each is the
// unweighted term; total = sum of w_i * term_i).
struct GeneratorLossTerms {
  torch::Tensor total;
  torch::Tensor image, labels, sparsity, score, traj;
};

// L_G = w1 L_image + w2 L_labels + w3 L_sparsity + w4 L_score + w5 L_traj.
// The map terms are 0 when !use_maps (aux may then be all undefined), the
// label term 0 when !use_labels. Undefined aux members count as 0.
GeneratorLossTerms TotalGeneratorLoss(const ModelConfig& config,
                                      const AuxLosses& aux,
                                      const torch::Tensor& score,
                                      const torch::Tensor& traj);

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_LOSSES_H_
