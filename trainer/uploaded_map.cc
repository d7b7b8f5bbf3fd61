#include "trainer/uploaded_map.h"

#include <spdlog/spdlog.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/file.h"
#include "common/status.h"
#include "predictor/model_config.h"
#include "serving/engine.h"
#include "serving/loader.h"
#include "serving/scene_upload.h"
#include "trainer/training_data.h"

namespace dcm::trainer {

absl::StatusOr<AddedScene> EncodeSceneAsUpload(const std::string& model_dir,
                                               const SceneData& scene,
                                               const std::string& data_root,
                                               const std::string& map_file) {
  const std::string json_path = model_dir + "/model.json";
  ASSIGN_OR_RETURN(const std::string text, ReadFileToString(json_path));
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.contains("config") || !j.contains("scenes") ||
      !j["scenes"].is_array()) {
    return absl::DataLossError(
        absl::StrCat(json_path, ": not a model description"));
  }
  ASSIGN_OR_RETURN(const predictor::ModelConfig config,
                   predictor::ModelConfigFromJson(j["config"]));
  std::vector<serving::SceneInfo> trained;
  for (const nlohmann::json& s : j["scenes"]) {
    absl::StatusOr<serving::SceneInfo> info = serving::SceneInfoFromJson(s);
    if (!info.ok()) {
      return absl::DataLossError(
          absl::StrCat(json_path, ": ", info.status().message()));
    }
    trained.push_back(*std::move(info));
  }

  serving::SceneUpload upload;
  upload.scene = scene.spec.name;
  upload.world_from_pixel = WorldFromPixelOf(scene);
  if (!upload.world_from_pixel) {
    return absl::FailedPreconditionError(absl::StrCat(
        "scene '", scene.spec.name,
        "': no homography to derive the uploaded scene's scale from"));
  }
  const std::string image = Resolve(data_root, scene.spec.reference_image);
  ASSIGN_OR_RETURN(upload.image_bytes, ReadFileToString(image));
  absl::StatusOr<serving::PreparedUpload> prepared =
      serving::PrepareUpload(upload);
  if (!prepared.ok()) {
    return absl::Status(prepared.status().code(),
                        absl::StrCat(image, ": ", prepared.status().message()));
  }
  AddedScene added{.name = scene.spec.name,
                   .height = prepared->height,
                   .width = prepared->width,
                   .scale = serving::DerivedUploadScale(
                       *upload.world_from_pixel, prepared->height,
                       prepared->width, trained),
                   .map_file = ""};
  if (!config.use_maps) return added;
  ASSIGN_OR_RETURN(const std::shared_ptr<const serving::LoadedWeights> weights,
                   serving::LoadWeights(model_dir, config, /*version=*/0));
  const std::filesystem::path parent =
      std::filesystem::path(map_file).parent_path();
  if (!parent.empty()) RETURN_IF_ERROR(MakeDirectories(parent.string()));
  RETURN_IF_ERROR(serving::EncodeImageToMapFile(*weights, prepared->rgb,
                                                prepared->height,
                                                prepared->width, map_file)
                      .status());
  added.map_file = map_file;
  return added;
}

absl::StatusOr<std::vector<AddedScene>> EncodeScenesAsUploads(
    const std::string& model_dir, const std::string& name,
    const std::vector<SceneData>& unseen, const std::string& data_root) {
  std::vector<AddedScene> added;
  for (const SceneData& scene : unseen) {
    const std::string file =
        absl::StrCat(model_dir, "/../uploaded/", scene.spec.name, "/map.pt");
    ASSIGN_OR_RETURN(AddedScene a,
                     EncodeSceneAsUpload(model_dir, scene, data_root, file));
    spdlog::info(
        "{}: the unseen scene {} as an upload: {}x{} px, scale {:.3f} px per "
        "unit{}",
        name, a.name, a.width, a.height, a.scale,
        a.map_file.empty() ? "" : absl::StrCat(", map ", a.map_file));
    added.push_back(std::move(a));
  }
  return added;
}

}  // namespace dcm::trainer
