#include "trainer/commands.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/file.h"
#include "common/status.h"
#include "maps/background.h"
#include "maps/render.h"
#include "synth/synth.h"
#include "trainer/dataset.h"
#include "trainer/evaluate.h"
#include "trainer/loo.h"
#include "trainer/loo_summary.h"
#include "trainer/uploaded_map.h"
#include "trainer/render_data.h"
#include "trainer/summary.h"
#include "trainer/train.h"
#include "trainer/windows.h"

namespace dcm::trainer {

absl::StatusOr<std::vector<SceneSpec>> SelectScenes(
    const SceneSelection& selection) {
  std::vector<SceneSpec> all;
  if (selection.scene_file.empty()) {
    ASSIGN_OR_RETURN(all, ParseSceneFile(BuiltinEthUcyScenes(),
                                         "trainer/scenes/ethucy.json"));
  } else {
    ASSIGN_OR_RETURN(all, ReadSceneFile(selection.scene_file));
  }
  if (selection.only.empty()) return all;
  std::vector<SceneSpec> chosen;
  std::vector<std::string> names;
  for (const SceneSpec& s : all) names.push_back(s.name);
  for (const std::string& want : selection.only) {
    auto it = std::find_if(all.begin(), all.end(),
                           [&](const SceneSpec& s) { return s.name == want; });
    if (it == all.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--scenes: unknown scene '", want,
                       "' (known: ", absl::StrJoin(names, ", "), ")"));
    }
    chosen.push_back(*it);
  }
  return chosen;
}

absl::Status RunDataSummary(const DataSummaryOptions& options) {
  if (options.scenes.protocol == "loo") return RunLooDataSummary(options);
  ASSIGN_OR_RETURN(const std::vector<SceneSpec> specs,
                   SelectScenes(options.scenes));
  std::vector<SceneSummary> summaries;
  for (const SceneSpec& spec : specs) {
    spdlog::info("loading scene {} ({} annotations)", spec.name,
                 AnnotationFormatName(spec.format));
    ASSIGN_OR_RETURN(const SceneData scene,
                     LoadScene(spec, options.scenes.data_root));
    SplitOptions split;
    split.disjoint_agents = options.disjoint_splits;
    summaries.push_back(Summarize(scene, WindowOptions{}, split));
  }
  return PrintSummary(FormatSummaryTable(summaries), SummaryToJson(summaries),
                      options.json_path);
}

absl::Status RunDataSynth(const DataSynthOptions& options) {
  ASSIGN_OR_RETURN(const synth::Scene scene, synth::Generate(options.scene));
  RETURN_IF_ERROR(synth::WriteScene(scene, options.out_dir));
  std::printf(
      "wrote scene '%s' (%zu agents, %d frames, seed %llu) to %s; description "
      "%s/scenes.json\n",
      options.scene.name.c_str(), scene.tracks.size(), options.scene.num_frames,
      static_cast<unsigned long long>(options.scene.seed),
      options.out_dir.c_str(), options.out_dir.c_str());
  return absl::OkStatus();
}

absl::Status RunDataRender(const DataRenderOptions& options) {
  ASSIGN_OR_RETURN(const std::vector<SceneSpec> specs,
                   SelectScenes(options.scenes));
  maps::LabelOptions labels;
  labels.margin_px = options.label_margin_px;
  labels.coverage = options.label_coverage;
  for (const SceneSpec& spec : specs) {
    ASSIGN_OR_RETURN(const SceneData scene,
                     LoadScene(spec, options.scenes.data_root));
    ASSIGN_OR_RETURN(
        const RenderedScene r,
        RenderScene(scene, options.scenes.data_root, labels, options.out_dir));
    std::printf("%s: %s\n", spec.name.c_str(), r.tracks_png.c_str());
    for (size_t i = 0; i < r.label_pngs.size(); ++i) {
      std::printf("%s: %s (%s)\n", spec.name.c_str(), r.label_pngs[i].c_str(),
                  r.label_stats[i].c_str());
    }
  }
  return absl::OkStatus();
}

absl::Status RunBackground(const BackgroundCommandOptions& options) {
  if (options.frames_dir.empty() == options.video_path.empty()) {
    return absl::InvalidArgumentError(
        "give exactly one of --frames DIR or --video FILE");
  }
  maps::BackgroundOptions background;
  background.max_frames = options.max_frames;
  int last_percent = -1;
  background.progress = [&last_percent](int done, int total) {
    const int percent = 100 * done / std::max(total, 1);
    if (percent / 10 != last_percent / 10 || done == total) {
      spdlog::info("median background: {}/{} frames loaded", done, total);
      last_percent = percent;
    }
  };
  absl::StatusOr<cv::Mat> image =
      options.frames_dir.empty()
          ? maps::MedianOfVideo(options.video_path, background)
          : maps::MedianOfFolder(options.frames_dir, background);
  if (!image.ok()) return image.status();
  RETURN_IF_ERROR(maps::WritePng(options.out_path, *image));
  std::printf("wrote %s (%dx%d)\n", options.out_path.c_str(), image->cols,
              image->rows);
  return absl::OkStatus();
}

absl::StatusOr<Split> ParseSplit(const std::string& name) {
  for (Split s : {Split::kTrain, Split::kVal, Split::kTest}) {
    if (name == SplitName(s)) return s;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "--split: unknown split '", name, "' (known: train, val, test)"));
}

absl::Status RunEval(const EvalOptions& options) {
  ASSIGN_OR_RETURN(const Split split_kind, ParseSplit(options.split));
  std::vector<std::unique_ptr<WindowPredictor>> models;
  for (const std::string& name : options.models) {
    ASSIGN_OR_RETURN(auto model, MakeBaseline(name));
    // The leave-one-scene-out protocol predicts in metres, as the field.
    if (options.scenes.protocol == "loo")
      model = PredictInMetres(std::move(model));
    models.push_back(std::move(model));
  }
  if (models.empty() && options.checkpoints.empty())
    return absl::InvalidArgumentError(
        "--model or --checkpoint: nothing to evaluate");
  std::vector<SceneData> scenes;
  EvaluateOptions eval;
  const bool loo = options.scenes.protocol == "loo";
  if (loo) {
    ASSIGN_OR_RETURN(
        scenes, LoadLooEvalScenes(LooSourceOf(options.scenes), split_kind));
    eval.windows = LooWindowOptions();
  } else {
    ASSIGN_OR_RETURN(const std::vector<SceneSpec> specs,
                     SelectScenes(options.scenes));
    for (const SceneSpec& spec : specs) {
      spdlog::info("loading scene {}", spec.name);
      ASSIGN_OR_RETURN(SceneData scene,
                       LoadScene(spec, options.scenes.data_root));
      scenes.push_back(std::move(scene));
    }
  }
  // The leave-one-scene-out test scenes are unseen: a checkpoint predicts
  // them as uploads (trainer/uploaded_map.h).
  if (options.select_on != "none" && options.select_on != "map" &&
      options.select_on != "labels") {
    return absl::InvalidArgumentError(
        absl::StrCat("select_on must be none, map or labels, got '",
                     options.select_on, "'"));
  }
  SampleSelection selection;
  selection.ground = options.select_on == "map" ? SampleSelection::Ground::kMap
                     : options.select_on == "labels"
                         ? SampleSelection::Ground::kLabels
                         : SampleSelection::Ground::kNone;
  selection.candidates = options.select_candidates;
  selection.data_root = options.scenes.data_root;
  selection.labels.coverage = options.select_label_coverage;
  selection.labels.margin_px = options.select_label_margin;
  const std::vector<SceneData> no_uploads;
  const bool uploads = loo && split_kind == Split::kTest;
  for (const std::string& dir : options.checkpoints) {
    std::filesystem::path path = std::filesystem::path(dir).lexically_normal();
    if (!path.has_filename()) path = path.parent_path();
    std::string name = path.filename() == "best"
                           ? path.parent_path().filename().string()
                           : path.filename().string();
    if (options.zero_maps) name += "-zero-maps";
    if (selection.ground != SampleSelection::Ground::kNone)
      name += "-on-" + options.select_on;
    if (selection.ground == SampleSelection::Ground::kLabels &&
        selection.labels.coverage != 0.5)
      name += absl::StrCat("-coverage-", selection.labels.coverage);
    if (selection.ground == SampleSelection::Ground::kLabels &&
        selection.labels.margin_px != 3)
      name += absl::StrCat("-margin-", selection.labels.margin_px);
    ASSIGN_OR_RETURN(
        const std::vector<AddedScene> added,
        EncodeScenesAsUploads(dir, name, uploads ? scenes : no_uploads,
                              LooSourceOf(options.scenes).image_root));
    ASSIGN_OR_RETURN(
        auto model, LoadLearnedPredictor(dir, name, /*threads=*/1, options.seed,
                                         options.zero_maps, added, selection));
    models.push_back(std::move(model));
  }
  eval.split = split_kind;
  eval.num_samples = options.num_samples;
  eval.data_root = options.scenes.data_root;
  std::vector<EvaluationResult> results;
  for (auto& model : models) {
    spdlog::info("evaluating {} on the {} split of {} scene(s)", model->name(),
                 options.split, scenes.size());
    ASSIGN_OR_RETURN(EvaluationResult r, Evaluate(*model, scenes, eval));
    if (r.fallbacks > 0) {
      spdlog::warn("{}: {} agent(s) fell back to constant velocity", r.model,
                   r.fallbacks);
    }
    results.push_back(std::move(r));
    if (options.plots_dir.empty()) continue;
    RETURN_IF_ERROR(MakeDirectories(options.plots_dir));
    for (const SceneData& scene : scenes) {
      const WindowOptions windows = eval.windows;
      const SplitWindows split = SplitByTime(scene, MakeWindows(scene, windows),
                                             SplitOptions{}, windows);
      const std::string path =
          absl::StrCat(options.plots_dir, "/", scene.spec.name, "_",
                       model->name(), "_examples.png");
      RETURN_IF_ERROR(
          RenderExamplePredictions(*model, scene, options.scenes.data_root,
                                   split[split_kind], windows, 6, path));
      spdlog::info("wrote {}", path);
      if (options.num_samples > 1) {
        const std::string samples_path =
            absl::StrCat(options.plots_dir, "/", scene.spec.name, "_",
                         model->name(), "_samples.png");
        RETURN_IF_ERROR(RenderExamplePredictions(
            *model, scene, options.scenes.data_root, split[split_kind],
            windows, 3, samples_path, options.num_samples));
        spdlog::info("wrote {}", samples_path);
      }
    }
  }
  const std::string samples =
      options.num_samples == 1
          ? "single sample"
          : absl::StrCat("best of ", options.num_samples, " per agent");
  if (options.scenes.protocol == "loo") {
    std::printf("Leave-one-scene-out, ADE / FDE in metres (%s split)\n%s\n",
                options.split.c_str(), FormatLooTable(results).c_str());
  }
  std::printf("ADE / FDE in pixels, %s split, %s\n%s\n", options.split.c_str(),
              samples.c_str(), FormatTable(results, /*metres=*/false).c_str());
  std::printf("ADE / FDE in metres\n%s\n",
              FormatTable(results, /*metres=*/true).c_str());
  const std::string sample_tables = FormatSampleMarkdown(results);
  std::fputs(sample_tables.c_str(), stdout);
  if (!options.json_path.empty()) {
    RETURN_IF_ERROR(WriteFileAtomically(options.json_path,
                                        ResultsToJson(results).dump(2) + "\n"));
  }
  if (!options.markdown_path.empty()) {
    RETURN_IF_ERROR(WriteFileAtomically(
        options.markdown_path,
        absl::StrCat("ADE / FDE in pixels (", options.split, " split, ",
                     samples, ")\n\n", FormatMarkdownTable(results, false),
                     "\nADE / FDE in metres\n\n",
                     FormatMarkdownTable(results, true), "\n", sample_tables)));
  }
  return absl::OkStatus();
}

}  // namespace dcm::trainer
