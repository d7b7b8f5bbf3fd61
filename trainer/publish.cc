#include "trainer/publish.h"

#include <filesystem>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "common/file.h"
#include "common/status.h"
#include "store/store.h"

#ifndef DCM_SOURCE_COMMIT
#define DCM_SOURCE_COMMIT "unknown"
#endif

namespace dcm::trainer {

absl::StatusOr<PublishedVersions> PublishModel(const std::string& model_dir,
                                               const std::string& store_root,
                                               const nlohmann::json& metadata) {
  ASSIGN_OR_RETURN(const std::string model_text,
                   ReadFileToString(model_dir + "/model.json"));
  const nlohmann::json model =
      nlohmann::json::parse(model_text, nullptr, false);
  if (model.is_discarded() || !model.contains("config") ||
      !model.contains("scenes")) {
    return absl::DataLossError(
        absl::StrCat(model_dir, "/model.json: not a model description"));
  }
  ASSIGN_OR_RETURN(auto store,
                   store::CheckpointStore::Create(
                       {.root = store_root, .create_if_missing = true}));
  // Leftovers of killed publishers (unlocked, untouched for 10 minutes; the
  // servers' scans clean too). A failure here must not stop publishing.
  store->CleanStaleStaging(absl::Minutes(10)).IgnoreError();
  nlohmann::json common = metadata;
  common["model_config"] = model["config"];
  common["scenes"] = model["scenes"];
  common["source_commit"] = SourceCommit();

  PublishedVersions published;
  {
    ASSIGN_OR_RETURN(auto writer, store->BeginVersion(store::Kind::kWeights));
    for (const char* file : {"generator.pt", "discriminator.pt",
                             "map_auxiliary.pt", "model.json"}) {
      const std::string from = model_dir + "/" + file;
      if (!std::filesystem::exists(from))
        continue;  // No aux networks without maps.
      RETURN_IF_ERROR(CopyFile(from, writer->dir() + "/" + file));
    }
    ASSIGN_OR_RETURN(published.weights, writer->Commit(common));
  }
  if (!model["config"].value("use_maps", true)) return published;
  for (size_t i = 0; i < model["scenes"].size(); ++i) {
    const nlohmann::json& scene = model["scenes"][i];
    const std::string name = scene.value("name", "");
    ASSIGN_OR_RETURN(auto writer, store->BeginVersion(store::Kind::kMap, name));
    RETURN_IF_ERROR(CopyFile(absl::StrCat(model_dir, "/maps/", i, "/map.pt"),
                             writer->dir() + "/map.pt"));
    nlohmann::json map_metadata = common;
    map_metadata["scene"] = scene;
    map_metadata["weights_version"] = published.weights;
    ASSIGN_OR_RETURN(published.maps[name], writer->Commit(map_metadata));
  }
  return published;
}

}  // namespace dcm::trainer
