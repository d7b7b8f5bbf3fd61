// `dcm-train train` and `dcm-train experiment`: training learned models on
// real or synthetic scenes, and the paper's Table I (learned rows beside the
// Linear and constant-velocity baselines), with pictures.
#ifndef DCM_TRAINER_EXPERIMENT_H_
#define DCM_TRAINER_EXPERIMENT_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "trainer/commands.h"
#include "trainer/train.h"

namespace dcm::trainer {

struct TrainCommandOptions {
  SceneSelection scenes;
  // With scenes.protocol "loo": the test scene (eth, hotel, univ, zara1,
  // zara2). The model trains on its training recordings (one map each) and
  // selects on their val files; its test files are predicted as an
  // uploaded scene (trainer/uploaded_map.h), and again with that map zeroed.
  std::string test_scene;
  // Paper row: sgan, sgan-p, ours, ours-no-pooling, ours-no-labels.
  std::string row = "ours";
  // Training options; train.model is replaced by the row's config with the
  // overrides below applied.
  TrainOptions train;
  // Overrides of the row's model config; < 0 keeps the default.
  int map_features = -1;
  int resnet_base_width = -1;
  int best_k = -1;
  // ModelConfig::variety_per_agent when 0 / 1; -1 keeps the row's.
  int variety_per_agent = -1;
  // ModelConfig::variety_mean_weight when >= 0.
  double variety_mean_weight = -1;
  // ModelConfig::w_off_walkable / off_walkable_sigma_px when >= 0 / > 0.
  double w_off_walkable = -1;
  double off_walkable_sigma_px = -1;
  // ModelConfig::off_walkable_random_only when 0 / 1; -1 keeps the row's.
  int off_walkable_random_only = -1;
  // ModelConfig::mode_first_sample when 0 / 1; -1 keeps the row's.
  int mode_first_sample = -1;
  // ModelConfig::noise_dim when >= 0; noise_mix "global" / "per-agent"
  // (empty keeps the row's).
  int noise_dim = -1;
  std::string noise_mix;
  int aux_patches_per_scene = -1;
  // 1 / 0 force ModelConfig::residual_decoder on / off; -1 keeps the row's.
  int residual_decoder = -1;
  // ModelConfig::patch_jitter_px when >= 0.
  double patch_jitter_px = -1;
  // ModelConfig::map_init_std when >= 0.
  double map_init_std = -1;
  // ModelConfig::map_predictor_grad when >= 0.
  double map_predictor_grad = -1;
  // ModelConfig::patch_size (the generator's and discriminator's map patch)
  // when > 0.
  int patch_size = 0;
  // ModelConfig::patch_stride (dilated patch read) when > 0.
  int patch_stride = 0;
  // Sets ModelConfig::decoder_map_read (the decoder reads the map along its
  // prediction; rows without maps are unaffected).
  bool decoder_map_read = false;
  // SplitOptions::disjoint_agents: no training window holds a pedestrian who
  // is also in a validation or test window.
  bool disjoint_splits = false;
  // ModelConfig::w_score / w_traj (w4 / w5) when >= 0.
  double w_score = -1;
  double w_traj = -1;
  // "ade" or "rel-l2" sets ModelConfig::traj_loss_ade; empty keeps the row's.
  std::string traj_loss;
  // Publish the selected model into this checkpoint store; empty = don't.
  std::string store_dir;
  // Test-split evaluation after training: best-of-K samples besides the
  // single-sample numbers.
  int best_of = 20;
};
// Trains one row, evaluates it on the test split, writes example
// predictions and map pictures under train.out_dir and publishes to the
// store when asked.
absl::Status RunTrain(const TrainCommandOptions& options);

struct ExperimentOptions {
  SceneSelection scenes;
  std::string out_dir;
  // Generate a synthetic scene under out_dir and train briefly on it
  // (about two minutes in all) instead of the given scenes. Unless
  // `quick_keeps_learned` is set, the learned rows then use 3 epochs,
  // MapEncoder_R stem width 16 and one aux patch per step.
  bool quick = false;
  bool quick_keeps_learned = false;
  uint64_t synth_seed = 1;
  // Rows of the table, in order: the paper's, then their variety-trained
  // twins ("-20v", ModelConfigForRow).
  std::vector<std::string> rows = {
      "linear",          "cv",          "sgan",
      "sgan-p",          "ours",        "ours-no-pooling",
      "ours-no-labels",  "sgan-20v",    "sgan-p-20v",
      "ours-20v",        "ours-no-pooling-20v", "ours-no-labels-20v"};
  // Training options shared by the learned rows (model config per row).
  TrainCommandOptions learned;
};
// Runs every row and writes out_dir/table1.md and table1.json (single sample
// and best-of-K, ADE / FDE in pixels and metres), the runs' loss curves,
// example predictions per scene and the learned maps' pictures.
//
// With scenes.protocol "loo": per test scene (scenes.only, default all
// five) the baselines in metres and every learned row trained as `train
// --protocol loo` trains it (run in out_dir/runs/<row>/<scene>-s<seed>; the
// unseen scene predicted with its uploaded map, and the map zeroed as
// <row>-zero-maps); out_dir/loo_table.md and loo_table.json gather the
// scenes (rewritten after each, so a long run can be watched). Seeds are
// separate invocations into one out_dir; scripts/loo_table.py OUT_DIR/runs
// adds means and standard errors over them.
absl::Status RunExperiment(const ExperimentOptions& options);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_EXPERIMENT_H_
