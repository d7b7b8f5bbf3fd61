#include "trainer/loo.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/file.h"
#include "common/status.h"

namespace dcm::trainer {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Returns `relative` under `root` as an absolute path.
std::string Absolute(const std::string& root, const std::string& relative) {
  return fs::absolute(fs::path(root) / relative).lexically_normal().string();
}

// Makes every mask or polygon path of a label description absolute.
void AbsoluteLabelPaths(const std::string& root, json* labels) {
  for (auto& [layer, sources] : labels->items()) {
    if (!sources.is_array()) continue;
    for (json& source : sources) {
      for (const char* key : {"mask", "polygons"}) {
        if (source.is_object() && source.contains(key) &&
            source[key].is_string()) {
          source[key] = Absolute(root, source[key].get<std::string>());
        }
      }
    }
  }
}

// The recording's spec with its image-root paths made absolute.
SceneSpec AbsoluteSpec(const LooRecording& r, const std::string& image_root) {
  SceneSpec spec = r.spec;
  if (!spec.homography.file.empty())
    spec.homography.file = Absolute(image_root, spec.homography.file);
  spec.reference_image = Absolute(image_root, spec.reference_image);
  AbsoluteLabelPaths(image_root, &spec.labels);
  return spec;
}

// The .txt files of `dir`, sorted by name.
absl::StatusOr<std::vector<fs::path>> TextFiles(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return absl::NotFoundError(
        absl::StrCat(dir.string(),
                     ": not a directory (expected the layout "
                     "<data-root>/<scene>/{train,val,test}/)"));
  }
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.is_regular_file() && entry.path().extension() == ".txt")
      files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

// The recording a file of split folder `split` belongs to: its stem without
// the "_train" / "_val" suffix.
std::string RecordingOf(const fs::path& file, Split split) {
  std::string stem = file.stem().string();
  const std::string suffix = absl::StrCat("_", SplitName(split));
  if (split != Split::kTest && absl::EndsWith(stem, suffix))
    stem.resize(stem.size() - suffix.size());
  return stem;
}

class MetresPredictor final : public WindowPredictor {
 public:
  explicit MetresPredictor(std::unique_ptr<WindowPredictor> inner)
      : inner_(std::move(inner)) {}

  std::string name() const override { return inner_->name(); }
  int64_t fallbacks() const override { return inner_->fallbacks(); }

  absl::StatusOr<std::vector<std::vector<predictor::Trajectory>>> Predict(
      const SceneData& scene, const std::vector<std::vector<Point2>>& observed,
      int pred_len, int num_samples) override {
    std::vector<std::vector<Point2>> metres = observed;
    for (auto& track : metres) {
      for (Point2& p : track) p = scene.homography.PixelToWorld(p);
    }
    ASSIGN_OR_RETURN(auto samples,
                     inner_->Predict(scene, metres, pred_len, num_samples));
    for (auto& sample : samples) {
      for (auto& track : sample) {
        for (Point2& p : track) p = scene.homography.WorldToPixel(p);
      }
    }
    return samples;
  }

 private:
  const std::unique_ptr<WindowPredictor> inner_;
};

}  // namespace

absl::StatusOr<std::vector<LooRecording>> ParseLooDescription(
    const std::string& text, const std::string& source) {
  ASSIGN_OR_RETURN(const std::vector<SceneSpec> specs,
                   ParseSceneFile(text, source));
  // ParseSceneFile checked the JSON and every scene's shared fields.
  const json root = json::parse(text);
  std::vector<LooRecording> recordings;
  for (size_t i = 0; i < specs.size(); ++i) {
    const json& j = root["scenes"][i];
    const std::string where = absl::StrCat(
        source, ": scenes[", i, "] (recording '", specs[i].name, "')");
    LooRecording r;
    r.spec = specs[i];
    if (r.spec.format != AnnotationFormat::kSgan) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, ": field 'format': the layout's files are \"sgan\""));
    }
    for (auto [field, value] : {std::pair{"camera", &r.camera},
                                std::pair{"walkable_mask", &r.walkable_mask}}) {
      if (!j.contains(field) || !j[field].is_string() ||
          j[field].get<std::string>().empty()) {
        return absl::InvalidArgumentError(absl::StrCat(
            where, ": field '", field, "': must be a non-empty string"));
      }
      *value = j[field].get<std::string>();
    }
    recordings.push_back(std::move(r));
  }
  return recordings;
}

std::vector<std::string> LooScene::TrainingRecordingsOfTestCamera() const {
  std::vector<std::string> names;
  const std::string& camera = test_recordings.front().camera;
  for (const LooRecording& r : training_recordings) {
    if (r.camera == camera) names.push_back(r.spec.name);
  }
  return names;
}

absl::StatusOr<std::vector<std::string>> LooSceneNames(
    const LooSource& source) {
  std::error_code ec;
  if (!fs::is_directory(source.data_root, ec)) {
    return absl::NotFoundError(
        absl::StrCat(source.data_root, ": data root is not a directory"));
  }
  std::vector<std::string> all;
  for (const auto& entry : fs::directory_iterator(source.data_root)) {
    if (entry.is_directory() && fs::is_directory(entry.path() / "test"))
      all.push_back(entry.path().filename().string());
  }
  std::sort(all.begin(), all.end());
  if (all.empty()) {
    return absl::NotFoundError(absl::StrCat(
        source.data_root,
        ": no <scene>/test/ folder (expected the leave-one-scene-out layout)"));
  }
  if (source.only.empty()) return all;
  for (const std::string& want : source.only) {
    if (std::find(all.begin(), all.end(), want) == all.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--scenes: unknown scene '", want,
                       "' (known: ", absl::StrJoin(all, ", "), ")"));
    }
  }
  return source.only;
}

absl::StatusOr<LooScene> LoadLooScene(const LooSource& source,
                                      const std::string& name) {
  std::vector<LooRecording> described;
  if (source.description_file.empty()) {
    ASSIGN_OR_RETURN(described,
                     ParseLooDescription(BuiltinEthUcyLooScenes(),
                                         "trainer/scenes/ethucy_loo.json"));
  } else {
    ASSIGN_OR_RETURN(const std::string text,
                     ReadFileToString(source.description_file));
    ASSIGN_OR_RETURN(described,
                     ParseLooDescription(text, source.description_file));
  }
  std::map<std::string, const LooRecording*> by_name;
  for (const LooRecording& r : described) by_name[r.spec.name] = &r;

  // Files per recording, in the order train, val (test files on their own).
  std::map<std::string, std::vector<SceneFile>> training_files;
  std::vector<SceneFile> test_files;
  std::vector<LooRecording> test_recordings;
  const fs::path scene_dir = fs::path(source.data_root) / name;
  for (Split split : {Split::kTrain, Split::kVal, Split::kTest}) {
    ASSIGN_OR_RETURN(const std::vector<fs::path> files,
                     TextFiles(scene_dir / SplitName(split)));
    for (const fs::path& file : files) {
      const std::string recording = RecordingOf(file, split);
      auto it = by_name.find(recording);
      if (it == by_name.end()) {
        return absl::InvalidArgumentError(
            absl::StrCat(file.string(), ": recording '", recording,
                         "' is not in the leave-one-scene-out description"));
      }
      const SceneFile scene_file{fs::absolute(file).string(), split};
      if (split == Split::kTest) {
        test_files.push_back(scene_file);
        test_recordings.push_back(*it->second);
      } else {
        training_files[recording].push_back(scene_file);
      }
    }
  }
  if (test_files.empty()) {
    return absl::NotFoundError(
        absl::StrCat((scene_dir / "test").string(), ": no .txt files"));
  }
  for (const LooRecording& r : test_recordings) {
    if (r.camera != test_recordings.front().camera) {
      return absl::InvalidArgumentError(absl::StrCat(
          (scene_dir / "test").string(), ": its files are of two cameras (",
          test_recordings.front().camera, ", ", r.camera,
          "); one test scene has one map"));
    }
  }

  SceneFilesOptions rounding;
  rounding.round_decimals = 4;  // Social GAN's np.around(..., decimals=4).
  LooScene scene;
  scene.name = name;
  for (const auto& [recording, files] : training_files) {
    const LooRecording& r = *by_name.at(recording);
    ASSIGN_OR_RETURN(SceneData data,
                     LoadSceneFiles(AbsoluteSpec(r, source.image_root), files,
                                    "", rounding));
    data.spec.annotations = files.front().path;  // All: data.segments.
    scene.training.push_back(std::move(data));
    scene.training_recordings.push_back(r);
  }
  SceneSpec test_spec =
      AbsoluteSpec(test_recordings.front(), source.image_root);
  test_spec.name = name;
  test_spec.annotations = test_files.front().path;
  ASSIGN_OR_RETURN(scene.test,
                   LoadSceneFiles(test_spec, test_files, "", rounding));
  scene.test_recordings = std::move(test_recordings);
  return scene;
}

absl::StatusOr<std::vector<SceneData>> LoadLooEvalScenes(
    const LooSource& source, Split split) {
  ASSIGN_OR_RETURN(const std::vector<std::string> names, LooSceneNames(source));
  std::vector<SceneData> scenes;
  for (const std::string& name : names) {
    spdlog::info("loading leave-one-scene-out scene {}", name);
    ASSIGN_OR_RETURN(LooScene scene, LoadLooScene(source, name));
    if (split == Split::kTest) {
      scenes.push_back(std::move(scene.test));
      continue;
    }
    for (SceneData& recording : scene.training) {
      recording.spec.name = absl::StrCat(name, "/", recording.spec.name);
      scenes.push_back(std::move(recording));
    }
  }
  return scenes;
}

std::string FormatLooTable(const std::vector<EvaluationResult>& results) {
  if (results.empty()) return "";
  auto cell = [](const predictor::DisplacementStats& s) {
    return absl::StrFormat("%.3f / %.3f", s.ade, s.fde);
  };
  std::string out = absl::StrFormat("%-14s %8s", "scene", "samples");
  for (const auto& r : results) out += absl::StrFormat(" | %15s", r.model);
  out += "\n";
  for (size_t s = 0; s < results[0].scenes.size(); ++s) {
    const SceneErrors& first = results[0].scenes[s];
    out += absl::StrFormat("%-14s %8d", first.scene, first.metres.count);
    for (const auto& r : results)
      out += absl::StrFormat(" | %15s", cell(r.scenes[s].metres));
    out += "\n";
  }
  out += absl::StrFormat("%-14s %8s", "average", "");
  for (const auto& r : results)
    out += absl::StrFormat(" | %15s", cell(r.average_metres));
  return out + "\n";
}

WindowOptions LooWindowOptions() {
  WindowOptions options;
  options.obs_len = 8;
  options.pred_len = 12;
  options.min_agents = 2;
  return options;
}

std::unique_ptr<WindowPredictor> PredictInMetres(
    std::unique_ptr<WindowPredictor> inner) {
  return std::make_unique<MetresPredictor>(std::move(inner));
}

}  // namespace dcm::trainer
