// The leave-one-scene-out test scene's map on the real data: the trainer's
// path (EncodeSceneAsUpload, what `train --protocol loo` evaluates with) and
// the server's (ModelManager::UploadScene of the same image into a store
// the model was published to) give the same map tensor and scale, and so
// the same point prediction. A small slice: one training recording, a few
// training windows, one epoch. Skips without the real data.
#include "trainer/uploaded_map.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>

#include "common/file.h"
#include "predictor/deep_context_model.h"
#include "predictor/model_config.h"
#include "serving/engine.h"
#include "serving/model_manager.h"
#include "store/store.h"
#include "tests/testing/paths.h"
#include "trainer/loo.h"
#include "trainer/publish.h"
#include "trainer/test_util.h"
#include "trainer/training_data.h"

namespace dcm::trainer {
namespace {

LooSource RealSource() {
  LooSource source;
  source.image_root = dcm::testing::EthUcyRoot();
  source.data_root = dcm::testing::EnvOr(
      "DCM_ETHUCY_LOO_ROOT", (source.image_root + "/../ethucy_loo").c_str());
  source.only = {"eth"};
  return source;
}

TEST(UploadedMapRealDataTest, TheServersUploadAndTheExperimentAgree) {
  const LooSource source = RealSource();
  if (!std::filesystem::exists(source.data_root + "/eth/test") ||
      !std::filesystem::exists(source.image_root + "/eth/H.txt")) {
    GTEST_SKIP() << "leave-one-scene-out data not found at "
                 << source.data_root << " or images at " << source.image_root
                 << "; skipping";
  }
  absl::StatusOr<LooScene> loo = LoadLooScene(source, "eth");
  ASSERT_TRUE(loo.ok()) << loo.status();
  // One training recording (hotel), 8 validation windows.
  const SceneData* hotel = nullptr;
  for (const SceneData& s : loo->training)
    if (s.spec.name == "biwi_hotel") hotel = &s;
  ASSERT_NE(hotel, nullptr);
  PrepareOptions prepare;
  prepare.windows = LooWindowOptions();
  absl::StatusOr<SceneTrainingData> prepared =
      PrepareScene(*hotel, source.image_root, prepare);
  ASSERT_TRUE(prepared.ok()) << prepared.status();
  prepared->windows[static_cast<int>(Split::kVal)].resize(8);

  const std::string dir = testing::FreshTempDir("uploaded_map_test");
  TrainOptions options;
  absl::StatusOr<predictor::ModelConfig> config =
      predictor::ModelConfigForRow("ours-20v");
  ASSERT_TRUE(config.ok());
  options.model = *config;
  options.model.resnet_base_width = 8;
  options.model.aux_patches_per_scene = 1;
  options.model.best_k = 2;
  options.model.obs_len = LooWindowOptions().obs_len;
  options.model.pred_len = LooWindowOptions().pred_len;
  options.epochs = 1;
  options.windows_per_epoch = 8;
  options.batch_size = 8;
  options.progress = false;
  options.out_dir = dir + "/run";
  absl::StatusOr<TrainResult> trained = Train({*prepared}, options);
  ASSERT_TRUE(trained.ok()) << trained.status();
  // One epoch of 8 windows: one batch.
  ASSERT_EQ(trained->history.size(), 1u);
  EXPECT_EQ(trained->history[0].windows, 8);

  // The experiment's path.
  absl::StatusOr<AddedScene> added = EncodeSceneAsUpload(
      trained->best_dir, loo->test, source.image_root, dir + "/eth/map.pt");
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_EQ(added->name, "eth");
  EXPECT_EQ(added->height, 480);
  EXPECT_EQ(added->width, 640);

  // The server's: publish, then upload the same image with its homography.
  const std::string store_root = dir + "/store";
  ASSERT_TRUE(PublishModel(trained->best_dir, store_root, {}).ok());
  auto manager = serving::ModelManager::Create(
      {.store_root = store_root,
       .use_inotify = false,
       .poll_interval = absl::ZeroDuration()});
  ASSERT_TRUE(manager.ok()) << manager.status();
  ASSERT_TRUE((*manager)->Start().ok());
  serving::SceneUpload upload;
  upload.scene = "eth";
  upload.world_from_pixel = WorldFromPixelOf(loo->test);
  absl::StatusOr<std::string> image =
      ReadFileToString(source.image_root + "/eth/reference.png");
  ASSERT_TRUE(image.ok());
  upload.image_bytes = *image;
  absl::StatusOr<serving::UploadResult> uploaded =
      (*manager)->UploadScene(upload);
  ASSERT_TRUE(uploaded.ok()) << uploaded.status();
  auto store = store::CheckpointStore::Create({.root = store_root});
  ASSERT_TRUE(store.ok());
  auto version =
      (*store)->OpenVersion(store::Kind::kMap, "eth", uploaded->map_version);
  ASSERT_TRUE(version.ok()) << version.status();

  absl::StatusOr<torch::Tensor> server_map =
      predictor::ReadMapFile(version->files.at("map.pt"));
  absl::StatusOr<torch::Tensor> experiment_map =
      predictor::ReadMapFile(added->map_file);
  ASSERT_TRUE(server_map.ok()) << server_map.status();
  ASSERT_TRUE(experiment_map.ok()) << experiment_map.status();
  EXPECT_EQ(server_map->sizes(), experiment_map->sizes());
  EXPECT_TRUE(torch::equal(*server_map, *experiment_map));
  // Not a constant: the encoder saw the image.
  EXPECT_GT(experiment_map->std().item<double>(), 0.0);

  auto servable = (*manager)->Acquire("eth");
  ASSERT_TRUE(servable.ok()) << servable.status();
  EXPECT_DOUBLE_EQ((*servable)->scene.scale, added->scale);

  // The same point prediction (sample 0 is the noise's mode) for the first
  // test window.
  const SplitWindows split = SplitByTime(
      loo->test, MakeWindows(loo->test, LooWindowOptions()), SplitOptions{},
      LooWindowOptions());
  ASSERT_FALSE(split[Split::kTest].empty());
  const Window& window = split[Split::kTest].front();
  std::vector<std::vector<Point2>> observed;
  for (const AgentWindow& a : window.agents)
    observed.emplace_back(a.pixel.begin(),
                          a.pixel.begin() + LooWindowOptions().obs_len);
  absl::StatusOr<std::unique_ptr<WindowPredictor>> model =
      LoadLearnedPredictor(trained->best_dir, "ours-20v", 1, 1, false,
                           {*added});
  ASSERT_TRUE(model.ok()) << model.status();
  const int pred_len = LooWindowOptions().pred_len;
  auto ours = (*model)->Predict(loo->test, observed, pred_len, 1);
  ASSERT_TRUE(ours.ok()) << ours.status();
  serving::WindowInput input{
      .servable = *servable, .observed = observed, .num_samples = 1, .seed = 7};
  const serving::WindowInput* inputs[] = {&input};
  auto served = serving::PredictWindows(inputs);
  ASSERT_TRUE(served.ok()) << served.status();
  ASSERT_EQ((*ours)[0].size(), observed.size());
  for (size_t b = 0; b < observed.size(); ++b) {
    for (int p = 0; p < pred_len; ++p) {
      EXPECT_NEAR((*ours)[0][b][p].x, (*served)[0][0][b][p].x, 1e-3);
      EXPECT_NEAR((*ours)[0][b][p].y, (*served)[0][0][b][p].y, 1e-3);
    }
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace dcm::trainer
