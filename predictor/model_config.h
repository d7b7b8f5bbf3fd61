// ModelConfig: every hyper-parameter of the Deep Context Maps model (Social
// GAN generator + discriminator, context maps, map decoders/encoder, loss
// weights). A plain struct with documented defaults; it goes into checkpoint
// manifests as JSON. This header does not include LibTorch.
//
// The paper's table rows are flags of one code path:
//   S-GAN           use_maps=false use_pooling=false
//   S-GAN-P         use_maps=false use_pooling=true
//   Ours            use_maps=true  use_pooling=true  use_labels=true
//   Ours no pooling use_maps=true  use_pooling=false use_labels=true
//   Ours no labels  use_maps=true  use_pooling=true  use_labels=false
// (see ModelConfigForRow). Choices where the paper is silent: docs/model.md.
#ifndef DCM_PREDICTOR_MODEL_CONFIG_H_
#define DCM_PREDICTOR_MODEL_CONFIG_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "nlohmann/json.hpp"

namespace dcm::predictor {

// Distribution of the generator's noise z.
enum class NoiseType { kGaussian = 0, kUniform = 1 };  // N(0,1) / U(-1,1)
// kGlobal: one z per window, shared by its agents (released sgan-p models);
// kPerAgent: one z per agent (SGAN's 'ped').
enum class NoiseMix { kGlobal = 0, kPerAgent = 1 };

struct ModelConfig {
  // ---- Sequence lengths (the paper's O and P). ----
  int obs_len = 10;
  int pred_len = 8;

  // ---- Generator (released sgan-p sizes). ----
  // E: Linear(2 -> E) embedding of a normalised displacement.
  int embedding_dim = 16;
  // LSTM hidden sizes of the generator's encoder and decoder.
  int encoder_hidden = 32;
  int decoder_hidden = 32;
  // Hidden width of the context MLP [H_enc (+ bottleneck), mlp, H_dec - noise].
  int mlp_dim = 64;
  // PoolHiddenNet output size P and its hidden width (SGAN hard-codes 512).
  int bottleneck_dim = 8;
  int pool_hidden = 512;
  // Noise z (enters only through the decoder's initial hidden state).
  // 0 disables noise (deterministic generator). Must be < decoder_hidden.
  int noise_dim = 8;
  NoiseType noise_type = NoiseType::kGaussian;
  NoiseMix noise_mix = NoiseMix::kGlobal;
  // Social pooling (PoolHiddenNet, once after the encoder) in the generator.
  bool use_pooling = true;
  // true: every decoder step outputs a change of the previous step's
  // displacement (step_k = step_{k-1} + hidden2pos(h_k), step_0 = the last
  // observed displacement) and hidden2pos starts at zero, so an untrained
  // generator predicts constant velocity and training learns the deviations
  // from it (docs/model.md). false: SGAN's step_k = hidden2pos(h_k).
  bool residual_decoder = true;

  // ---- Discriminator (released sgan-p: 'global' D with hidden 48). ----
  int disc_embedding_dim = 16;
  int disc_hidden = 48;
  int disc_mlp_dim = 64;
  // true: classifier input = PoolHiddenNet(h) pooled at the first observed
  // position (SGAN d_type 'global'); false: classifier input = h ('local').
  bool disc_pooling = true;

  // ---- Context maps. ----
  // Generator (and discriminator) read map patches; aux losses are trained.
  bool use_maps = true;
  // The semantic label loss L_labels (w2) is used. Requires use_maps.
  bool use_labels = true;
  // F_map, channels of every map. 2 because MapEncoder_R's head ends in 2
  // channels and L_image compares its output with M (docs/model.md).
  int map_features = 2;
  // Standard deviation of the maps' Gaussian initialisation (mean 0).
  double map_init_std = 0.1;
  // Side of the square patch C_{i,t} read at each position (samples).
  int patch_size = 10;
  // Spacing of the patch's samples in map pixels: 1 = a patch_size x
  // patch_size crop (the paper); s > 1 = a dilated read of the same
  // patch_size x patch_size samples spread over (patch_size - 1) * s + 1
  // pixels, i.e. a wider view at the same cost (docs/model.md). Not in the
  // paper.
  int patch_stride = 1;
  // The generator's decoder also reads the map: at every predicted step its
  // input is concat(Linear(step), MapDecoder_P(patch at the position reached
  // so far)), i.e. the map along the path it is predicting, not only where
  // the agent has been (the paper reads observed positions only, Eq. 2).
  // Only with use_maps. Not in the paper (docs/model.md).
  bool decoder_map_read = false;
  // Training only: the generator reads each observed step's patch at the
  // position plus N(0, patch_jitter_px^2) pixels per axis (the trainer draws
  // it; inference reads the exact positions). Not in the paper: without it
  // the maps memorise the training tracks pixel by pixel (docs/training.md).
  // 0 = off (the paper).
  double patch_jitter_px = 0;
  // How much of the predictor's gradient (L_traj, L_score through the
  // generator's patches) reaches the maps: 1 = all (the paper), 0 = none, so
  // the maps learn only from the auxiliary losses (image, labels, sparsity)
  // and cannot memorise training tracks; the generator still reads them.
  // In between, the gradient is scaled. Training only: the forward values are
  // the same for every setting (docs/training.md).
  double map_predictor_grad = 1.0;
  // Size of MapDecoder_P's output e_m (concatenated with e_t).
  int map_embedding_dim = 16;
  // Random patches per scene for L_image / L_labels / L_sparsity, and their
  // side in map pixels. aux_patch_size >= 64 (MapEncoder_R has stride 32;
  // its BatchNorm needs >= 2x2 values per channel even for one patch).
  int aux_patch_size = 64;
  int aux_patches_per_scene = 2;
  // Channel width of MapEncoder_R's ResNet18 stem (64 = real ResNet18; 16
  // costs ~16x less compute). Stage widths are 1x, 2x, 4x, 8x this.
  int resnet_base_width = 64;
  // The epsilon of the paper's finite-difference kernels.
  double sparsity_epsilon = 1.0;

  // ---- Loss weights (paper IV.C) and loss options. ----
  double w_image = 0.05;    // w1
  double w_labels = 0.05;   // w2
  double w_sparsity = 0.5;  // w3
  double w_score = 1.0;     // w4 (adversarial)
  double w_traj = 0.1;      // w5
  // L_traj on pixel displacements (true, the paper's units: w4/w5 were
  // tuned for them) or on normalised displacements rel/scale (false).
  bool traj_loss_in_pixels = true;
  // L_traj as the ADE itself (false: SGAN's squared errors of the relative
  // displacements): per agent the mean over the P steps of the Euclidean
  // distance between predicted and true absolute positions. The metric the
  // model is selected and judged by, and robust to the few windows where a
  // pedestrian stops or turns sharply (docs/model.md).
  bool traj_loss_ade = false;
  // Best-of-k ("variety") L_traj, SGAN section 8: the trainer draws best_k
  // samples and calls VarietyL2Loss. 1 = plain L_traj.
  int best_k = 1;
  // The variety loss keeps the best of the k samples per agent (true:
  // minADE as Trajectron++ scores it) instead of per window (false: Social
  // GAN's rule, one sample index for all agents of a window). With global
  // noise (one z per window) per-agent selection still trains every z.
  bool variety_per_agent = false;
  // With best_k > 1: L_traj = the variety loss + this weight x the mean over
  // the k samples of the plain per-agent L_traj. The variety loss alone
  // trains only each agent's best sample, so the others drift as far as
  // they like (on the real data best-of-20 fell to 6.3 px while one sample's
  // error rose to 19.9 px); this term keeps every sample near the truth
  // (docs/training.md). 0 = Social GAN's variety loss.
  double variety_mean_weight = 0.0;
  // Sample 0 of every prediction uses z = 0, the mode of the noise
  // distribution: the model's point prediction; samples 1..K-1 are random
  // draws as usual. In variety training (best_k > 1) sample 0 is then drawn
  // at z = 0 too and trained with the plain L_traj, and the variety loss
  // (with its mean term) covers samples 1..k-1: the mode learns the best
  // single guess while the random samples spread out to cover the other
  // futures. A caller asking for one sample gets the best guess, one asking
  // for K gets it plus K-1 alternatives. false = every sample random
  // (Social GAN).
  bool mode_first_sample = false;
  // Weight of the off-walkable loss (predictor::OffWalkableLoss): every
  // point of every sample drawn in training is scored on a penalty image
  // of the scene's label layers (maps::OffWalkableDensity; the labels the
  // map's L_labels sees, so no more than the paper's partial labels), and
  // the mean is added to L_G with this weight. 0 = off (the paper).
  double w_off_walkable = 0.0;
  // The Gaussian of that penalty image, in pixels.
  double off_walkable_sigma_px = 3.0;
  // With mode_first_sample and best_k > 1: score only the random samples
  // (1..k-1), leaving the mode, the point prediction, to L_traj.
  bool off_walkable_random_only = false;
  // BCE targets. d_real_label < 1 is one-sided label smoothing; fake and
  // generator targets are deterministic (docs/model.md, SGAN bug G2).
  double d_real_label = 0.9;
  double d_fake_label = 0.0;
  double g_target_label = 1.0;
};

// Returns OK if the config is usable, else INVALID_ARGUMENT naming the field.
absl::Status ValidateModelConfig(const ModelConfig& config);

// Serialises every field (enums as strings: "gaussian"/"uniform",
// "global"/"per_agent").
nlohmann::json ModelConfigToJson(const ModelConfig& config);

// Parses a config. Missing fields keep their defaults, except
// residual_decoder: a config without it predates the field and gets false
// (SGAN's decoder). An unknown field, a
// wrongly typed value or a config failing ValidateModelConfig gives
// INVALID_ARGUMENT naming the field.
absl::StatusOr<ModelConfig> ModelConfigFromJson(const nlohmann::json& json);

// Returns the default config with the flags of one paper row: "sgan",
// "sgan-p", "ours", "ours-no-pooling", "ours-no-labels"; the suffix "-20v"
// (e.g. "ours-20v") adds Social GAN's variety loss with best_k = 20, the
// row's variety-trained twin. INVALID_ARGUMENT for another name.
absl::StatusOr<ModelConfig> ModelConfigForRow(absl::string_view row);

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_MODEL_CONFIG_H_
