// Training the Deep Context Maps model (and its ablations, the paper's S-GAN
// rows): alternating discriminator and generator steps per batch with Adam,
// all scenes jointly (one network, one map per scene), model selection by
// validation ADE, resumable, seeded. This header does not include LibTorch.
#ifndef DCM_TRAINER_TRAIN_H_
#define DCM_TRAINER_TRAIN_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "maps/labels.h"
#include "predictor/model_config.h"
#include "trainer/distributed.h"
#include "trainer/evaluate.h"
#include "trainer/training_data.h"

namespace dcm::trainer {

struct TrainOptions {
  predictor::ModelConfig model;
  // Passes over the training windows. Default: 200 (the paper).
  int epochs = 200;
  // Windows trained on per epoch: the first this many of the epoch's
  // shuffled order (a different subset every epoch); 0 = all. Bounds an
  // epoch's time on large training sets (the leave-one-scene-out protocol's
  // 9k-29k samples).
  int64_t windows_per_epoch = 0;
  // Windows per batch (all their agents together). Default: 32 (the paper).
  int batch_size = 32;
  // Adam learning rates. Default: 5e-3 for both (the paper).
  double g_learning_rate = 5e-3;
  double d_learning_rate = 5e-3;
  // The maps' learning rate as a multiple of g_learning_rate, and their
  // (L2, Adam-coupled) weight decay. Default: 1 and 0 (the paper's single
  // generator optimiser).
  double map_learning_rate_scale = 1.0;
  double map_weight_decay = 0.0;
  // Clip the generator's / discriminator's gradient norm; 0 = no clipping.
  double g_clip = 0.0;
  double d_clip = 0.0;
  // Seed of everything random (initialisation, batch order, noise, patches).
  uint64_t seed = 1;
  // LibTorch intra-op threads. Default 1: the model's tensors are small, and
  // on this 2-core machine 2 OpenMP threads were up to 16x slower whenever
  // another process was busy (see README, "Measured figures").
  int threads = 1;
  // Directory for the training state (resume), the best model, the loss
  // history and the loss curves. Required.
  std::string out_dir;
  // Continue from out_dir/state if present (else start fresh).
  bool resume = false;
  // Stop after the epoch during which this many seconds have passed since
  // the start; 0 = no limit. The result says whether it stopped early.
  double time_limit_seconds = 0;
  // Early stopping: end training once `patience` epochs in a row have not
  // improved the best validation ADE (0 = run all epochs). The model is
  // selected by validation ADE either way; a resumed run applies the same
  // rule to its history, so it stops where the uninterrupted run stopped.
  int patience = 0;
  // Validation ADE / FDE (model selection, early stopping) are the expected
  // single-sample errors, averaged over this many noise draws per window:
  // one draw made the per-epoch validation error jump by ~0.4 px between
  // epochs on the real data's small validation splits.
  int val_samples = 4;
  // Model selection and early stopping by the validation best-of-K error
  // (per agent, the smallest ADE over K draws: what a variety-trained model
  // is for) instead of the expected single-sample error; 0 or 1 = single
  // sample; < 0 = best_k when the model is variety-trained (best_k > 1),
  // else single sample. Validation then draws max(val_samples, K) samples
  // per window and reports both.
  int select_best_of = -1;
  // Exponential moving average of the generator-side weights (networks and
  // maps) with this decay per step, 0 = off. When on, validation, model
  // selection and the saved best model use the averaged weights while
  // training continues on the raw ones (docs/training.md). The first steps
  // use the smaller decay (1 + t) / (10 + t), so the average forgets the
  // initialisation. Single process only.
  double ema_decay = 0;
  // Print a progress bar per epoch (on stderr) when true.
  bool progress = true;
  // Name used in logs and files (e.g. "ours").
  std::string run_name = "model";
  // Data-parallel training (docs/training.md, "Several processes"):
  // world_size > 1 makes this process one rank of a group. Each rank trains
  // on the windows of the scenes it owns (SceneOwner) and updates only
  // their maps; network gradients are summed every step. Only rank 0 writes
  // files and shows progress; every rank returns the same TrainResult.
  // A resumed group reads out_dir/state on every rank.
  DistributedOptions distributed;
};

// One epoch's means and the validation errors after it (pixels).
struct EpochStats {
  int epoch = 0;
  double d_loss = 0, g_total = 0, g_score = 0, g_traj = 0;
  double image = 0, labels = 0, sparsity = 0;
  // The off-walkable loss (0 unless ModelConfig::w_off_walkable > 0).
  double off_walkable = 0;
  double val_ade = 0, val_fde = 0;
  // Best-of-K validation errors (K = TrainOptions::select_best_of; 0 when
  // off).
  double val_min_ade = 0, val_min_fde = 0;
  double seconds = 0;
  int64_t windows = 0;
};

struct TrainResult {
  std::vector<EpochStats> history;
  int best_epoch = -1;
  // The selected epoch's validation errors (single sample, and best-of-K
  // when selecting by it).
  double best_val_ade = 0, best_val_fde = 0;
  double best_val_min_ade = 0, best_val_min_fde = 0;
  // out_dir/best: the selected model (networks, maps, model.json).
  std::string best_dir;
  bool stopped_early = false;     // by time_limit_seconds
  bool patience_stopped = false;  // by patience (early stopping)
  double seconds = 0;
};

// Trains on the train split of `scenes` and selects by the unweighted mean
// over scenes of the validation ADE (single sample). Writes out_dir/state
// every epoch, out_dir/best on improvement, out_dir/history.json and
// out_dir/loss_curves.png (rank 0 only). With options.distributed every
// rank of the group calls it with the same scenes and options; a group that
// cannot form or loses a rank is UNAVAILABLE / INTERNAL.
absl::StatusOr<TrainResult> Train(const std::vector<SceneTrainingData>& scenes,
                                  const TrainOptions& options);

// A scene the model was not trained on, predicted with the map in
// `map_file` (as DeepContextModel::SaveMap writes it; an uploaded scene's
// map, trainer/uploaded_map.h).
struct AddedScene {
  std::string name;
  int64_t height = 0;
  int64_t width = 0;
  // Pixels per normalised unit.
  double scale = 1.0;
  std::string map_file;
};

// Where a LearnedPredictor's samples should stay: of `candidates` samples
// drawn per agent it returns the K asked for that leave walkable ground
// least often (predictor::SelectOnGround; sample 0 stays the mode when the
// model has one). Scene-compliant rejection sampling at prediction time;
// the model is unchanged.
struct SampleSelection {
  enum class Ground {
    kNone,
    // Not walkable where MapDecoder_S's walkable score on the model's own
    // learned map is negative (needs a model with maps).
    kMap,
    // Not walkable where the scene's label layers (maps::BuildLabels of
    // its description with `labels`, masks read from `data_root`) say so:
    // the partial labels training sees, no more.
    kLabels,
  };
  Ground ground = Ground::kNone;
  // Samples drawn per agent; selection applies when this exceeds the K
  // asked for.
  int candidates = 0;
  std::string data_root;
  maps::LabelOptions labels;
};

// Loads the model saved in `model_dir` (a TrainResult::best_dir) as a
// WindowPredictor for the evaluation harness. It predicts scenes by name:
// those it was trained on and the `added` ones; any other is an error.
// `zero_maps` replaces every scene's map (the added ones' too) by zeros
// after loading (an ablation: what the predictor loses without the maps'
// content); a model without maps ignores it and `added`'s map files.
// `selection` picks the returned samples from more candidates
// (SampleSelection); Ground::kMap on a model without maps is
// INVALID_ARGUMENT.
absl::StatusOr<std::unique_ptr<WindowPredictor>> LoadLearnedPredictor(
    const std::string& model_dir, const std::string& name, int threads,
    uint64_t seed, bool zero_maps = false,
    const std::vector<AddedScene>& added = {},
    const SampleSelection& selection = {});

// Writes per scene of the model in `model_dir`: <scene>_map_pca.png (first
// three principal components of the map as RGB), <scene>_map_labels.png
// (decoded walkable / obstacle scores) and <scene>_map_image.png (decoded
// reference image), into `out_dir`. No-op for a model without maps.
absl::Status RenderLearnedMaps(const std::string& model_dir,
                               const std::string& out_dir);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_TRAIN_H_
