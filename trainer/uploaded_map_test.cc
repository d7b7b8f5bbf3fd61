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
#include "serving/engine.h"
#include "serving/model_manager.h"
#include "store/store.h"
#include "trainer/loo.h"
#include "trainer/loo_test_util.h"
#include "trainer/publish.h"
#include "trainer/test_util.h"
#include "trainer/training_data.h"

namespace dcm::trainer {
namespace {

TEST(UploadedMapRealDataTest, TheServersUploadAndTheExperimentAgree) {
  const LooSource source = testing::RealLooSource();
  if (!testing::HaveRealLooData(source)) {
    GTEST_SKIP() << "leave-one-scene-out data not found at "
                 << source.data_root << " or images at " << source.image_root
                 << "; skipping";
  }
  absl::StatusOr<LooScene> loo = LoadLooScene(source, "eth");
  ASSERT_TRUE(loo.ok()) << loo.status();
  const std::string dir = testing::FreshTempDir("uploaded_map_test");
  absl::StatusOr<TrainResult> trained = testing::TrainTinyLooModel(
      *loo, "biwi_hotel", source.image_root, dir + "/run");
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
