// The subcommands of dcm-train as library functions: trainer_main.cc parses
// flags into these Options and calls them. Each returns a Status; output goes
// to stdout (tables) and the files named in the options.
#ifndef DCM_TRAINER_COMMANDS_H_
#define DCM_TRAINER_COMMANDS_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "synth/options.h"
#include "trainer/scene_spec.h"

namespace dcm::trainer {

// Which scenes a command works on.
struct SceneSelection {
  // Root the scene description's paths are relative to.
  std::string data_root;
  // Scene description file; empty = the built-in ETH/UCY description.
  std::string scene_file;
  // Names of the scenes to use; empty = all in the description.
  std::vector<std::string> only;
  // "paper" (the scene descriptions, split on time) or "loo": the ETH/UCY
  // leave-one-scene-out layout at data_root (trainer/loo.h); scene_file is
  // then its description (default trainer/scenes/ethucy_loo.json) and only
  // names test scenes.
  std::string protocol = "paper";
  // For "loo": root of the cameras' homographies, reference images and masks
  // (../shared/data/ethucy); empty = <data_root>/../ethucy.
  std::string image_root;
};

// Returns the selected scene descriptions, in file order. INVALID_ARGUMENT
// names an unknown scene in `only`.
absl::StatusOr<std::vector<SceneSpec>> SelectScenes(
    const SceneSelection& selection);

struct DataSummaryOptions {
  SceneSelection scenes;
  // Also write the summary as JSON here ("-" = stdout instead of the table).
  std::string json_path;
  // Summarise the splits training would use with --disjoint-splits.
  bool disjoint_splits = false;
};
absl::Status RunDataSummary(const DataSummaryOptions& options);

// `dcm-train data synth`: writes a synthetic scene (docs/synthetic.md) in
// the real formats, with its scenes.json, into `out_dir`.
struct DataSynthOptions {
  std::string out_dir;
  // The generator's own options (synth/options.h), defaults included.
  synth::Options scene;
};
absl::Status RunDataSynth(const DataSynthOptions& options);

struct DataRenderOptions {
  SceneSelection scenes;
  // Directory the PNGs are written to.
  std::string out_dir;
  // Label building parameters (docs/labels.md).
  int label_margin_px = 3;
  double label_coverage = 0.5;
};
// Writes per scene the tracks over the reference image and the label layers.
absl::Status RunDataRender(const DataRenderOptions& options);

struct BackgroundCommandOptions {
  // Exactly one of: a folder of frames (read in name order) or a video file.
  std::string frames_dir;
  std::string video_path;
  // Output PNG.
  std::string out_path;
  // Frames sampled evenly at most.
  int max_frames = 64;
};
// Builds a reference image by the temporal median of the frames (the
// paper's Fig. 3) and writes it as PNG, showing progress on stderr.
absl::Status RunBackground(const BackgroundCommandOptions& options);

struct EvalOptions {
  SceneSelection scenes;
  // Baselines to evaluate ("linear", "cv"), one table column each.
  std::vector<std::string> models = {"linear"};
  // Trained models to evaluate too: run directories' best/ (or any
  // directory with a model.json), named by the run directory.
  std::vector<std::string> checkpoints;
  // Evaluate the checkpoints with their maps set to zero (an ablation).
  bool zero_maps = false;
  // Keep each checkpoint's samples on walkable ground (SampleSelection):
  // "none", "map" (the model's decoded map) or "labels" (the scenes'
  // partial label layers, the default LabelOptions training uses), choosing
  // the K samples of each agent from `select_candidates` draws.
  std::string select_on = "none";
  int select_candidates = 100;
  // The label coverage of select_on "labels" (maps::LabelOptions::coverage;
  // training's is 0.5). 1 selects on the full masks the evaluation scores
  // against: an oracle, for measuring what selection could do at best.
  double select_label_coverage = 0.5;
  // Their boundary margin (maps::LabelOptions::margin_px; training's is 3).
  // 0 with coverage 1 selects on exactly the masks the evaluation uses.
  int select_label_margin = 3;
  // Seed of the checkpoints' noise draws; `train` evaluates with its own
  // --seed, so the same seed reproduces a run's results.json exactly.
  uint64_t seed = 1;
  // "train", "val" or "test".
  std::string split = "test";
  // Samples drawn per window (K): Table I is best-of-K per agent, and the
  // sample metrics (minADE / minFDE per agent and per window, one-sample
  // errors, KDE-NLL, spread) use all K. Deterministic baselines return one.
  int num_samples = 1;
  // Write the results as JSON here; empty = don't.
  std::string json_path;
  // Write the Markdown table here; empty = don't.
  std::string markdown_path;
  // Write example predictions per scene and model as PNG here (one sample
  // for six test windows; with num_samples > 1 also every sample for
  // three); empty = don't.
  std::string plots_dir;
};
// Prints the paper's Table I (ADE / FDE in pixels, then in metres) and the
// sample metrics (trainer/evaluate.h FormatSampleMarkdown) for the chosen
// models and writes the requested files.
absl::Status RunEval(const EvalOptions& options);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_COMMANDS_H_
