// Publishing a trained model into the versioned checkpoint store
// (docs/store.md): the networks as one weights version, each scene's map as
// a map version of that scene.
#ifndef DCM_TRAINER_PUBLISH_H_
#define DCM_TRAINER_PUBLISH_H_

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "absl/status/statusor.h"

namespace dcm::trainer {

struct PublishedVersions {
  int64_t weights = 0;
  // Scene name -> its new map version.
  std::map<std::string, int64_t> maps;
};

// Copies the model saved in `model_dir` (a TrainResult::best_dir: network
// files, model.json, maps/<i>/map.pt) into the store at `store_root`
// (created if missing). `metadata` goes into every manifest (training data
// and its hash, validation metrics, ...); the model configuration, the scene
// list and the source commit are added here. Each version is staged and
// published atomically; a failure leaves earlier versions as they were.
absl::StatusOr<PublishedVersions> PublishModel(const std::string& model_dir,
                                               const std::string& store_root,
                                               const nlohmann::json& metadata);

// The source commit the binary was built from: 12 hex digits, with "-dirty"
// when tracked files differed from it, "unknown" outside git. Found at every
// build (cmake/SourceCommit.cmake).
const char* SourceCommit();

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_PUBLISH_H_
