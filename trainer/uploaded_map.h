// A scene the model never trained on, given the map the server's
// UploadScene would give it: the reference image's bytes decoded by
// serving::PrepareUpload, encoded by MapEncoder_R of the saved weights
// through serving::EncodeImageToMapFile, its scale by
// serving::DerivedUploadScale. The leave-one-scene-out protocol's test
// scenes are predicted this way. No LibTorch in this header.
#ifndef DCM_TRAINER_UPLOADED_MAP_H_
#define DCM_TRAINER_UPLOADED_MAP_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "trainer/dataset.h"
#include "trainer/train.h"

namespace dcm::trainer {

// Encodes `scene`'s reference image (resolved against `data_root`) with the
// model saved in `model_dir` (a TrainResult::best_dir) as an upload of it
// with its homography and no scale, writing the map to `map_file` (its
// directory is created). A model without maps writes nothing (map_file
// empty) and only the scale is derived. Errors name the file or the
// upload's field (serving/scene_upload.h); FAILED_PRECONDITION for a scene
// without a homography (the scale derives from it).
absl::StatusOr<AddedScene> EncodeSceneAsUpload(const std::string& model_dir,
                                               const SceneData& scene,
                                               const std::string& data_root,
                                               const std::string& map_file);

// EncodeSceneAsUpload of every scene of `unseen` with the model in
// `model_dir`, each map written to <model_dir>/../uploaded/<scene>/map.pt;
// logs one line per scene, naming the run `name`. The result is what
// LoadLearnedPredictor(model_dir, ..., added) takes to predict them (once
// encoded, for as many predictors as wanted, e.g. with and without
// zero_maps).
absl::StatusOr<std::vector<AddedScene>> EncodeScenesAsUploads(
    const std::string& model_dir, const std::string& name,
    const std::vector<SceneData>& unseen, const std::string& data_root);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_UPLOADED_MAP_H_
