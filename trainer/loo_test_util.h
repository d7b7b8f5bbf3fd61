// Helpers of the tests that train on a small slice of the real
// leave-one-scene-out data (trainer/uploaded_map_test.cc,
// tests/server/loo_e2e_test.cc). No LibTorch.
#ifndef DCM_TRAINER_LOO_TEST_UTIL_H_
#define DCM_TRAINER_LOO_TEST_UTIL_H_

#include <filesystem>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "predictor/model_config.h"
#include "tests/testing/paths.h"
#include "trainer/loo.h"
#include "trainer/train.h"
#include "trainer/training_data.h"

namespace dcm::trainer::testing {

// The real layout (DCM_ETHUCY_LOO_ROOT, default <DCM_ETHUCY_ROOT>/../
// ethucy_loo) with the images of DCM_ETHUCY_ROOT.
inline LooSource RealLooSource() {
  LooSource source;
  source.image_root = dcm::testing::EthUcyRoot();
  source.data_root = dcm::testing::EnvOr(
      "DCM_ETHUCY_LOO_ROOT", (source.image_root + "/../ethucy_loo").c_str());
  return source;
}

// Whether the real layout and images are there (else the tests skip).
inline bool HaveRealLooData(const LooSource& source) {
  return std::filesystem::exists(source.data_root + "/eth/test") &&
         std::filesystem::exists(source.image_root + "/eth/H.txt");
}

// Trains a tiny Ours-20v (ResNet stem 8, best-of-2, one epoch of 8
// windows, 8 validation windows) on the training recording `recording` of
// `scene` into `out_dir`, with the protocol's 8 observed / 12 predicted
// steps.
inline absl::StatusOr<TrainResult> TrainTinyLooModel(
    const LooScene& scene, const std::string& recording,
    const std::string& image_root, const std::string& out_dir) {
  const SceneData* data = nullptr;
  for (const SceneData& s : scene.training)
    if (s.spec.name == recording) data = &s;
  if (data == nullptr)
    return absl::NotFoundError(absl::StrCat("no recording ", recording));
  PrepareOptions prepare;
  prepare.windows = LooWindowOptions();
  absl::StatusOr<SceneTrainingData> prepared =
      PrepareScene(*data, image_root, prepare);
  if (!prepared.ok()) return prepared.status();
  prepared->windows[static_cast<int>(Split::kVal)].resize(8);
  TrainOptions options;
  absl::StatusOr<predictor::ModelConfig> config =
      predictor::ModelConfigForRow("ours-20v");
  if (!config.ok()) return config.status();
  options.model = *config;
  options.model.resnet_base_width = 8;
  options.model.aux_patches_per_scene = 1;
  options.model.best_k = 2;
  options.model.obs_len = prepare.windows.obs_len;
  options.model.pred_len = prepare.windows.pred_len;
  options.epochs = 1;
  options.windows_per_epoch = 8;
  options.batch_size = 8;
  options.progress = false;
  options.out_dir = out_dir;
  return Train({*prepared}, options);
}

}  // namespace dcm::trainer::testing

#endif  // DCM_TRAINER_LOO_TEST_UTIL_H_
