#include "trainer/experiment.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/file.h"
#include "common/status.h"
#include "store/sha256.h"
#include "synth/synth.h"
#include "trainer/dataset.h"
#include "trainer/evaluate.h"
#include "trainer/loo.h"
#include "trainer/loo_summary.h"
#include "trainer/publish.h"
#include "trainer/render_data.h"
#include "trainer/training_data.h"
#include "trainer/uploaded_map.h"

namespace dcm::trainer {
namespace {

// The selected scenes, loaded and prepared, with a description of the
// training data for manifests.
struct LoadedScenes {
  std::vector<SceneData> scenes;
  std::vector<SceneTrainingData> training;
  nlohmann::json data;
  // The data root the scenes were loaded from (their label masks, for the
  // evaluation's non-walkable shares).
  std::string data_root;
  WindowOptions windows;
  // The leave-one-scene-out protocol: the test scene, never trained on; its
  // windows are all test windows and it is predicted as an uploaded scene.
  // Empty for the paper protocol (the scenes' own test splits).
  std::vector<SceneData> unseen;
};

// Prepares `scene` for training and adds it to `loaded`; `files` are its
// annotation files (digested for the manifest).
absl::Status AddTrainingScene(SceneData scene,
                              const std::vector<std::string>& files,
                              const PrepareOptions& prepare,
                              LoadedScenes& loaded, std::string& digests) {
  const bool disjoint_splits = prepare.splits.disjoint_agents;
  ASSIGN_OR_RETURN(SceneTrainingData training,
                   PrepareScene(scene, loaded.data_root, prepare));
  nlohmann::json sha = nlohmann::json::array();
  for (const std::string& file : files) {
    ASSIGN_OR_RETURN(const store::FileDigest digest, store::Sha256File(file));
    digests += digest.sha256;
    sha.push_back(digest.sha256);
  }
  loaded.data["scenes"].push_back(
      {{"name", scene.spec.name},
       {"annotations", scene.spec.annotations},
       {"sha256", files.size() == 1 ? sha[0] : sha},
       {"scale_px", training.scale},
       {"windows",
        {{"train", training.windows[0].size()},
         {"val", training.windows[1].size()},
         {"test", training.windows[2].size()},
         {"train_samples_removed_shared", training.shared_removed}}}});
  spdlog::info(
      "scene {}: {}/{}/{} train/val/test windows{}, step scale {:.2f} px, "
      "labels {:.0f}% / {:.0f}%",
      scene.spec.name, training.windows[0].size(), training.windows[1].size(),
      training.windows[2].size(),
      disjoint_splits
          ? absl::StrCat(" (", training.shared_removed,
                         " training samples removed: pedestrians also "
                         "in val/test)")
          : std::string(),
      training.scale, 100 * training.labelled_fraction[0],
      100 * training.labelled_fraction[1]);
  loaded.scenes.push_back(std::move(scene));
  loaded.training.push_back(std::move(training));
  return absl::OkStatus();
}

// The scenes of `options.scenes`, split as `options.disjoint_splits` says;
// for the leave-one-scene-out protocol the training recordings of
// `options.test_scene` and, unseen, its test scene.
absl::StatusOr<LoadedScenes> LoadForTraining(
    const TrainCommandOptions& options) {
  const SceneSelection& selection = options.scenes;
  LoadedScenes loaded;
  loaded.data["scenes"] = nlohmann::json::array();
  loaded.data["disjoint_splits"] = options.disjoint_splits;
  PrepareOptions prepare;
  prepare.splits.disjoint_agents = options.disjoint_splits;
  std::string digests;
  if (selection.protocol == "loo") {
    if (options.test_scene.empty()) {
      return absl::InvalidArgumentError(
          "--test-scene is required with --protocol loo");
    }
    const LooSource source = LooSourceOf(selection);
    ASSIGN_OR_RETURN(LooScene loo, LoadLooScene(source, options.test_scene));
    loaded.data_root = source.image_root;
    loaded.windows = LooWindowOptions();
    loaded.data["protocol"] = "loo";
    loaded.data["test_scene"] = options.test_scene;
    prepare.windows = loaded.windows;
    for (SceneData& recording : loo.training) {
      std::vector<std::string> files;
      for (const SceneSegment& segment : recording.segments)
        files.push_back(segment.file);
      RETURN_IF_ERROR(AddTrainingScene(std::move(recording), files, prepare,
                                       loaded, digests));
    }
    loaded.unseen.push_back(std::move(loo.test));
  } else {
    ASSIGN_OR_RETURN(const std::vector<SceneSpec> specs,
                     SelectScenes(selection));
    loaded.data_root = selection.data_root;
    for (const SceneSpec& spec : specs) {
      ASSIGN_OR_RETURN(SceneData scene, LoadScene(spec, selection.data_root));
      RETURN_IF_ERROR(AddTrainingScene(
          std::move(scene), {Resolve(selection.data_root, spec.annotations)},
          prepare, loaded, digests));
    }
  }
  loaded.data["hash"] = store::Sha256Hex(digests);
  return loaded;
}

absl::StatusOr<predictor::ModelConfig> RowConfig(const TrainCommandOptions& o) {
  ASSIGN_OR_RETURN(predictor::ModelConfig c,
                   predictor::ModelConfigForRow(o.row));
  if (o.map_features > 0) c.map_features = o.map_features;
  if (o.resnet_base_width > 0) c.resnet_base_width = o.resnet_base_width;
  if (o.best_k > 0) c.best_k = o.best_k;
  if (o.variety_per_agent >= 0) c.variety_per_agent = o.variety_per_agent == 1;
  if (o.variety_mean_weight >= 0) c.variety_mean_weight = o.variety_mean_weight;
  if (o.mode_first_sample >= 0) c.mode_first_sample = o.mode_first_sample == 1;
  if (o.w_off_walkable >= 0) c.w_off_walkable = o.w_off_walkable;
  if (o.off_walkable_sigma_px > 0) c.off_walkable_sigma_px = o.off_walkable_sigma_px;
  if (o.off_walkable_random_only >= 0)
    c.off_walkable_random_only = o.off_walkable_random_only == 1;
  if (o.noise_dim >= 0) c.noise_dim = o.noise_dim;
  if (o.noise_mix == "global") {
    c.noise_mix = predictor::NoiseMix::kGlobal;
  } else if (o.noise_mix == "per-agent") {
    c.noise_mix = predictor::NoiseMix::kPerAgent;
  } else if (!o.noise_mix.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "noise_mix must be 'global' or 'per-agent', got '", o.noise_mix, "'"));
  }
  if (o.aux_patches_per_scene > 0)
    c.aux_patches_per_scene = o.aux_patches_per_scene;
  if (o.residual_decoder >= 0) c.residual_decoder = o.residual_decoder == 1;
  if (o.patch_jitter_px >= 0) c.patch_jitter_px = o.patch_jitter_px;
  if (o.map_init_std >= 0) c.map_init_std = o.map_init_std;
  if (o.map_predictor_grad >= 0) c.map_predictor_grad = o.map_predictor_grad;
  if (o.patch_size > 0) c.patch_size = o.patch_size;
  if (o.patch_stride > 0) c.patch_stride = o.patch_stride;
  if (o.decoder_map_read) c.decoder_map_read = true;
  if (o.w_score >= 0) c.w_score = o.w_score;
  if (o.w_traj >= 0) c.w_traj = o.w_traj;
  if (o.traj_loss == "ade") {
    c.traj_loss_ade = true;
  } else if (o.traj_loss == "rel-l2") {
    c.traj_loss_ade = false;
  } else if (!o.traj_loss.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "traj_loss must be 'ade' or 'rel-l2', got '", o.traj_loss, "'"));
  }
  RETURN_IF_ERROR(predictor::ValidateModelConfig(c));
  return c;
}

struct RowOutcome {
  // The test split; for the leave-one-scene-out protocol the unseen test
  // scene with its uploaded map.
  EvaluationResult single;
  // The selected model on the validation split, single sample, per scene
  // (for choosing settings without looking at the test split).
  EvaluationResult validation;
  EvaluationResult best_of;
  // Leave-one-scene-out with maps: the unseen scene with its map zeroed.
  std::optional<EvaluationResult> zeroed_single, zeroed_best_of;
  TrainResult train;
};

absl::StatusOr<EvaluationResult> EvaluateSplit(WindowPredictor& model,
                                               const LoadedScenes& loaded,
                                               int samples,
                                               Split split = Split::kTest) {
  EvaluateOptions eval;
  eval.windows = loaded.windows;
  eval.split = split;
  eval.num_samples = samples;
  eval.data_root = loaded.data_root;
  const bool unseen = split == Split::kTest && !loaded.unseen.empty();
  return Evaluate(model, unseen ? loaded.unseen : loaded.scenes, eval);
}

// Writes two pictures per scene for `model`: one sample for six test
// windows (<scene>_<model>_examples.png) and `num_samples` samples for three
// (<scene>_<model>_samples.png).
absl::Status WriteExamples(WindowPredictor& model, const LoadedScenes& loaded,
                           const std::string& data_root, const std::string& dir,
                           int num_samples) {
  RETURN_IF_ERROR(MakeDirectories(dir));
  for (size_t s = 0; s < loaded.scenes.size(); ++s) {
    const std::string prefix =
        absl::StrCat(dir, "/", loaded.scenes[s].spec.name, "_", model.name());
    RETURN_IF_ERROR(RenderExamplePredictions(
        model, loaded.scenes[s], data_root, loaded.training[s].windows[2],
        WindowOptions{}, 6, prefix + "_examples.png"));
    RETURN_IF_ERROR(RenderExamplePredictions(
        model, loaded.scenes[s], data_root, loaded.training[s].windows[2],
        WindowOptions{}, 3, prefix + "_samples.png", num_samples));
  }
  return absl::OkStatus();
}

absl::StatusOr<RowOutcome> TrainAndEvaluate(const LoadedScenes& loaded,
                                            const TrainCommandOptions& options,
                                            const std::string& run_dir,
                                            const std::string& pictures_dir) {
  TrainOptions train = options.train;
  ASSIGN_OR_RETURN(train.model, RowConfig(options));
  // The model observes and predicts what the protocol's windows hold.
  train.model.obs_len = loaded.windows.obs_len;
  train.model.pred_len = loaded.windows.pred_len;
  train.out_dir = run_dir;
  train.run_name = options.row;
  RowOutcome outcome;
  ASSIGN_OR_RETURN(outcome.train, Train(loaded.training, train));
  // Rank 0 alone evaluates, writes pictures and publishes.
  if (train.distributed.rank != 0) return outcome;
  // The unseen scenes' maps, encoded once for both predictors below.
  ASSIGN_OR_RETURN(const std::vector<AddedScene> uploads,
                   EncodeScenesAsUploads(outcome.train.best_dir, options.row,
                                         loaded.unseen, loaded.data_root));
  ASSIGN_OR_RETURN(std::unique_ptr<WindowPredictor> model,
                   LoadLearnedPredictor(outcome.train.best_dir, options.row,
                                        train.threads, train.seed,
                                        /*zero_maps=*/false, uploads));
  ASSIGN_OR_RETURN(outcome.single, EvaluateSplit(*model, loaded, 1));
  ASSIGN_OR_RETURN(outcome.validation,
                   EvaluateSplit(*model, loaded, 1, Split::kVal));
  ASSIGN_OR_RETURN(outcome.best_of,
                   EvaluateSplit(*model, loaded, options.best_of));
  if (!loaded.unseen.empty() && train.model.use_maps) {
    ASSIGN_OR_RETURN(
        std::unique_ptr<WindowPredictor> zeroed,
        LoadLearnedPredictor(outcome.train.best_dir, options.row + "-zero-maps",
                             train.threads, train.seed, /*zero_maps=*/true,
                             uploads));
    ASSIGN_OR_RETURN(outcome.zeroed_single, EvaluateSplit(*zeroed, loaded, 1));
    ASSIGN_OR_RETURN(outcome.zeroed_best_of,
                     EvaluateSplit(*zeroed, loaded, options.best_of));
  }
  // The paper protocol's pictures (its scenes' own test windows).
  if (loaded.unseen.empty()) {
    RETURN_IF_ERROR(WriteExamples(*model, loaded, options.scenes.data_root,
                                  pictures_dir + "/predictions",
                                  options.best_of));
  }
  if (train.model.use_maps) {
    RETURN_IF_ERROR(
        RenderLearnedMaps(outcome.train.best_dir,
                          absl::StrCat(pictures_dir, "/maps/", options.row)));
  }
  if (!options.store_dir.empty()) {
    nlohmann::json metadata;
    metadata["training_data"] = loaded.data;
    metadata["row"] = options.row;
    metadata["validation"] = {{"ade_px", outcome.train.best_val_ade},
                              {"fde_px", outcome.train.best_val_fde},
                              {"epoch", outcome.train.best_epoch}};
    metadata["test"] = ResultsToJson({outcome.single})["models"][0];
    ASSIGN_OR_RETURN(
        const PublishedVersions v,
        PublishModel(outcome.train.best_dir, options.store_dir, metadata));
    std::string maps;
    for (const auto& [scene, version] : v.maps)
      absl::StrAppend(&maps, " ", scene, "=v", version);
    spdlog::info("published weights v{} and maps{} to {}", v.weights, maps,
                 options.store_dir);
  }
  return outcome;
}

// The test-split tables (pixels, metres, best of k), the selected models'
// validation-split table and the sample metrics of the best-of-k
// evaluation.
std::string TableMarkdown(const std::vector<EvaluationResult>& single,
                          const std::vector<EvaluationResult>& best_of, int k,
                          const std::vector<EvaluationResult>& validation) {
  return absl::StrCat(
      "## ADE / FDE in pixels, test split, single sample\n\n",
      FormatMarkdownTable(single, false),
      "\n## ADE / FDE in metres, single sample\n\n",
      FormatMarkdownTable(single, true), "\n## ADE / FDE in pixels, best of ",
      k,
      " samples (per agent; deterministic baselines repeat their single "
      "sample)\n\n",
      FormatMarkdownTable(best_of, false),
      "\n## ADE / FDE in pixels, validation split (the selected models), "
      "single sample\n\n",
      FormatMarkdownTable(validation, false),
      "\n## Sample metrics, test split, ", k,
      " samples asked (docs/metrics.md)\n\n", FormatSampleMarkdown(best_of));
}

}  // namespace

absl::Status RunTrain(const TrainCommandOptions& options) {
  if (options.train.out_dir.empty())
    return absl::InvalidArgumentError("--out is required");
  ASSIGN_OR_RETURN(const LoadedScenes loaded, LoadForTraining(options));
  ASSIGN_OR_RETURN(const RowOutcome outcome,
                   TrainAndEvaluate(loaded, options, options.train.out_dir,
                                    options.train.out_dir));
  if (options.train.distributed.rank != 0) return absl::OkStatus();
  ASSIGN_OR_RETURN(auto cv, MakeBaseline("cv"));
  // The leave-one-scene-out protocol's constant velocity predicts in metres.
  if (!loaded.unseen.empty()) cv = PredictInMetres(std::move(cv));
  ASSIGN_OR_RETURN(const EvaluationResult cv_result,
                   EvaluateSplit(*cv, loaded, 1));
  ASSIGN_OR_RETURN(const EvaluationResult cv_val,
                   EvaluateSplit(*cv, loaded, 1, Split::kVal));
  std::vector<EvaluationResult> single = {cv_result, outcome.single};
  std::vector<EvaluationResult> best = {cv_result, outcome.best_of};
  if (outcome.zeroed_single) single.push_back(*outcome.zeroed_single);
  if (outcome.zeroed_best_of) best.push_back(*outcome.zeroed_best_of);
  const std::vector<EvaluationResult> val = {cv_val, outcome.validation};
  std::printf("ADE / FDE in pixels, test split, single sample\n%s\n",
              FormatTable(single, false).c_str());
  std::printf("best of %d\n%s", options.best_of,
              FormatTable(best, false).c_str());
  if (!loaded.unseen.empty()) {
    std::printf("Leave-one-scene-out, ADE / FDE in metres, single sample\n%s\n"
                "best of %d per agent\n%s",
                FormatLooTable(single).c_str(), options.best_of,
                FormatLooTable(best).c_str());
  }
  RETURN_IF_ERROR(
      WriteFileAtomically(
          options.train.out_dir + "/results.md",
          TableMarkdown(single, best, options.best_of, val)));
  nlohmann::json j = {{"single", ResultsToJson(single)},
                      {"best_of", ResultsToJson(best)},
                      {"validation", ResultsToJson(val)},
                      {"best_of_k", options.best_of},
                      {"training_data", loaded.data},
                      {"source_commit", SourceCommit()},
                      {"training",
                       {{"epochs_run", outcome.train.history.size()},
                        {"best_epoch", outcome.train.best_epoch},
                        {"best_val_ade_px", outcome.train.best_val_ade},
                        {"best_val_min_ade_px", outcome.train.best_val_min_ade},
                        {"seconds", outcome.train.seconds},
                        {"patience_stopped", outcome.train.patience_stopped},
                        {"time_limit_stopped", outcome.train.stopped_early}}}};
  return WriteFileAtomically(options.train.out_dir + "/results.json",
                             j.dump(2) + "\n");
}

namespace {

// Adds the scenes of `r` to the result of the same model in `into` (a new
// entry, in order, for a model not there yet).
void Gather(std::vector<EvaluationResult>& into, const EvaluationResult& r) {
  auto it = std::find_if(into.begin(), into.end(), [&](const EvaluationResult& e) {
    return e.model == r.model;
  });
  if (it == into.end()) {
    into.push_back(r);
    return;
  }
  for (const SceneErrors& scene : r.scenes) it->scenes.push_back(scene);
  it->fallbacks += r.fallbacks;
  AverageOverScenes(*it);
}

absl::Status RunLooExperiment(const ExperimentOptions& options,
                              TrainCommandOptions learned) {
  ASSIGN_OR_RETURN(const std::vector<std::string> test_scenes,
                   LooSceneNames(LooSourceOf(learned.scenes)));
  std::vector<EvaluationResult> single, best;
  nlohmann::json training = nlohmann::json::object();
  for (const std::string& scene : test_scenes) {
    learned.test_scene = scene;
    spdlog::info("test scene {}: loading its training recordings", scene);
    ASSIGN_OR_RETURN(const LoadedScenes loaded, LoadForTraining(learned));
    for (const std::string& row : options.rows) {
      if (row == "linear" || row == "cv") {
        ASSIGN_OR_RETURN(auto model, MakeBaseline(row));
        model = PredictInMetres(std::move(model));
        ASSIGN_OR_RETURN(const EvaluationResult r, EvaluateSplit(*model, loaded, 1));
        Gather(single, r);
        Gather(best, r);
        continue;
      }
      TrainCommandOptions row_options = learned;
      row_options.row = row;
      row_options.store_dir.clear();
      const std::string run = absl::StrCat(options.out_dir, "/runs/", row, "/",
                                           scene, "-s", learned.train.seed);
      ASSIGN_OR_RETURN(const RowOutcome outcome,
                       TrainAndEvaluate(loaded, row_options, run, run));
      Gather(single, outcome.single);
      Gather(best, outcome.best_of);
      if (outcome.zeroed_single.has_value()) {
        Gather(single, *outcome.zeroed_single);
        Gather(best, *outcome.zeroed_best_of);
      }
      training[row][scene] = {{"epochs_run", outcome.train.history.size()},
                              {"best_epoch", outcome.train.best_epoch},
                              {"seconds", outcome.train.seconds},
                              {"patience_stopped", outcome.train.patience_stopped},
                              {"time_limit_stopped", outcome.train.stopped_early},
                              {"run", run}};
    }
    std::printf("Leave-one-scene-out, ADE / FDE in metres, single sample\n%s\n"
                "best of %d per agent\n%s",
                FormatLooTable(single).c_str(), learned.best_of,
                FormatLooTable(best).c_str());
    RETURN_IF_ERROR(WriteFileAtomically(
        options.out_dir + "/loo_table.md",
        absl::StrCat("# Leave-one-scene-out, seed ", learned.train.seed,
                     "\n\n## ADE / FDE in metres, single sample (sample 0)\n\n```\n",
                     FormatLooTable(single), "```\n\n## ADE / FDE in metres, best of ",
                     learned.best_of, " per agent\n\n```\n", FormatLooTable(best),
                     "```\n\n## Sample metrics, ", learned.best_of,
                     " samples asked (docs/metrics.md)\n\n",
                     FormatSampleMarkdown(best))));
    const nlohmann::json j = {{"protocol", "loo"},
                              {"single", ResultsToJson(single)},
                              {"best_of", ResultsToJson(best)},
                              {"best_of_k", learned.best_of},
                              {"seed", learned.train.seed},
                              {"source_commit", SourceCommit()},
                              {"max_epochs", learned.train.epochs},
                              {"training", training}};
    RETURN_IF_ERROR(WriteFileAtomically(options.out_dir + "/loo_table.json",
                                        j.dump(2) + "\n"));
  }
  spdlog::info("wrote {}/loo_table.md and loo_table.json", options.out_dir);
  return absl::OkStatus();
}

}  // namespace

absl::Status RunExperiment(const ExperimentOptions& options) {
  if (options.out_dir.empty())
    return absl::InvalidArgumentError("--out is required");
  RETURN_IF_ERROR(MakeDirectories(options.out_dir));
  TrainCommandOptions learned = options.learned;
  learned.scenes = options.scenes;
  if (learned.scenes.protocol == "loo") {
    if (options.quick)
      return absl::InvalidArgumentError("--quick: not with --protocol loo");
    if (learned.scenes.data_root.empty())
      return absl::InvalidArgumentError("--data-root is required with --protocol loo");
    return RunLooExperiment(options, std::move(learned));
  }
  if (options.quick) {
    synth::Options synth;
    synth.seed = options.synth_seed;
    const std::string root = options.out_dir + "/synth";
    ASSIGN_OR_RETURN(const synth::Scene scene, synth::Generate(synth));
    RETURN_IF_ERROR(synth::WriteScene(scene, root));
    learned.scenes = SceneSelection{};
    learned.scenes.data_root = root;
    learned.scenes.scene_file = root + "/scenes.json";
    if (!options.quick_keeps_learned) {
      learned.train.epochs = 3;
      learned.resnet_base_width = 16;
      learned.aux_patches_per_scene = 1;
    }
    spdlog::info("quick: synthetic scene (seed {}) in {}", options.synth_seed,
                 root);
  }
  if (learned.scenes.data_root.empty()) {
    return absl::InvalidArgumentError("--data-root is required (or --quick)");
  }
  ASSIGN_OR_RETURN(const LoadedScenes loaded, LoadForTraining(learned));
  std::vector<EvaluationResult> single, best, validation;
  // Per learned row: what training did (epochs run, the selected epoch).
  nlohmann::json training = nlohmann::json::object();
  const bool has_variety_ours =
      std::find(options.rows.begin(), options.rows.end(), "ours-20v") !=
      options.rows.end();
  const std::string published_row = has_variety_ours ? "ours-20v" : "ours";
  for (const std::string& row : options.rows) {
    if (row == "linear" || row == "cv") {
      ASSIGN_OR_RETURN(auto model, MakeBaseline(row));
      spdlog::info("row {}: evaluating", row);
      ASSIGN_OR_RETURN(EvaluationResult r, EvaluateSplit(*model, loaded, 1));
      ASSIGN_OR_RETURN(EvaluationResult v,
                       EvaluateSplit(*model, loaded, 1, Split::kVal));
      validation.push_back(v);
      RETURN_IF_ERROR(WriteExamples(*model, loaded, learned.scenes.data_root,
                                    options.out_dir + "/predictions",
                                    learned.best_of));
      single.push_back(r);
      best.push_back(r);
      continue;
    }
    TrainCommandOptions row_options = learned;
    row_options.row = row;
    // Only the full model is published, its variety-trained twin when the
    // table has one (its samples are a distribution); the ablations are
    // for the table.
    if (row != published_row) row_options.store_dir.clear();
    ASSIGN_OR_RETURN(
        const RowOutcome outcome,
        TrainAndEvaluate(loaded, row_options, options.out_dir + "/runs/" + row,
                         options.out_dir));
    single.push_back(outcome.single);
    best.push_back(outcome.best_of);
    validation.push_back(outcome.validation);
    training[row] = {{"epochs_run", outcome.train.history.size()},
                     {"best_epoch", outcome.train.best_epoch},
                     {"best_val_ade_px", outcome.train.best_val_ade},
                     {"best_val_fde_px", outcome.train.best_val_fde},
                     {"patience_stopped", outcome.train.patience_stopped},
                     {"time_limit_stopped", outcome.train.stopped_early}};
    std::printf("%s\n", FormatTable(single, false).c_str());
    // The table so far, so a long run can be watched (and survives a stop).
    RETURN_IF_ERROR(
        WriteFileAtomically(options.out_dir + "/table1.md",
                            TableMarkdown(single, best, learned.best_of,
                                          validation)));
  }
  std::printf(
      "ADE / FDE in pixels, test split, single sample\n%s\nbest of %d\n%s",
      FormatTable(single, false).c_str(), learned.best_of,
      FormatTable(best, false).c_str());
  RETURN_IF_ERROR(WriteFileAtomically(
      options.out_dir + "/table1.md",
      TableMarkdown(single, best, learned.best_of, validation)));
  nlohmann::json j = {{"single", ResultsToJson(single)},
                      {"best_of", ResultsToJson(best)},
                      {"validation", ResultsToJson(validation)},
                      {"best_of_k", learned.best_of},
                      {"training_data", loaded.data},
                      {"source_commit", SourceCommit()},
                      {"max_epochs", learned.train.epochs},
                      {"training", training},
                      {"quick", options.quick}};
  RETURN_IF_ERROR(
      WriteFileAtomically(options.out_dir + "/table1.json", j.dump(2) + "\n"));
  spdlog::info("wrote {}/table1.md and table1.json", options.out_dir);
  return absl::OkStatus();
}

}  // namespace dcm::trainer
