// A leave-one-scene-out model served end to end on a small slice of the
// real data: trained on one recording, published, dcm-server (in-process,
// real gRPC on 127.0.0.1) gets the unseen eth scene's reference image by
// UploadScene with eth's homography and no scale, and Predict answers in
// metres for the first test windows score what the experiment's evaluation
// (the same model, the scene as an upload: trainer/uploaded_map.h) scores on
// those windows. Skips without the real data.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/file.h"
#include "dcm/v1/dcm.grpc.pb.h"
#include "server/server.h"
#include "tests/server/server_fixture.h"
#include "trainer/evaluate.h"
#include "trainer/loo.h"
#include "trainer/loo_test_util.h"
#include "trainer/publish.h"
#include "trainer/test_util.h"
#include "trainer/training_data.h"
#include "trainer/uploaded_map.h"
#include "trainer/windows.h"

namespace dcm::server {
namespace {

// `scene` up to (and including) frame `last_frame`: its windows are a
// prefix of the scene's.
trainer::SceneData Head(const trainer::SceneData& scene, int64_t last_frame) {
  trainer::SceneData head = scene;
  head.frames.erase(std::upper_bound(head.frames.begin(), head.frames.end(),
                                     last_frame),
                    head.frames.end());
  std::vector<trainer::Track> tracks;
  for (trainer::Track& t : head.tracks) {
    t.pixel.erase(t.pixel.upper_bound(last_frame), t.pixel.end());
    t.world.erase(t.world.upper_bound(last_frame), t.world.end());
    if (!t.pixel.empty()) tracks.push_back(std::move(t));
  }
  head.tracks = std::move(tracks);
  return head;
}

using dcm::testing::Context;

TEST(LooServedE2ETest, PredictOnTheUploadedSceneScoresAsTheExperiment) {
  const trainer::LooSource source = trainer::testing::RealLooSource();
  if (!trainer::testing::HaveRealLooData(source)) {
    GTEST_SKIP() << "leave-one-scene-out data not found at "
                 << source.data_root << " or images at " << source.image_root
                 << "; skipping";
  }
  dcm::testing::UseOneTorchThread();
  absl::StatusOr<trainer::LooScene> loo =
      trainer::LoadLooScene(source, "eth");
  ASSERT_TRUE(loo.ok()) << loo.status();
  const std::string dir = trainer::testing::FreshTempDir("loo_e2e_test");
  absl::StatusOr<trainer::TrainResult> trained =
      trainer::testing::TrainTinyLooModel(*loo, "biwi_hotel",
                                          source.image_root, dir + "/run");
  ASSERT_TRUE(trained.ok()) << trained.status();

  // The slice: eth's test scene up to the end of its 10th window.
  const trainer::WindowOptions windows = trainer::LooWindowOptions();
  const trainer::SceneData& test = loo->test;
  const std::vector<trainer::Window> all = trainer::MakeWindows(test, windows);
  ASSERT_GE(all.size(), 10u);
  const trainer::SceneData slice =
      Head(test, test.frames[all[9].start_index + windows.seq_len() - 1]);
  const trainer::SplitWindows split =
      trainer::SplitByTime(slice, trainer::MakeWindows(slice, windows),
                           trainer::SplitOptions{}, windows);
  const std::vector<trainer::Window>& slice_windows =
      split[trainer::Split::kTest];
  ASSERT_EQ(slice_windows.size(), 10u);

  // The experiment's figures on the slice: sample 0 (the mode).
  absl::StatusOr<std::vector<trainer::AddedScene>> uploads =
      trainer::EncodeScenesAsUploads(trained->best_dir, "ours-20v", {slice},
                                     source.image_root);
  ASSERT_TRUE(uploads.ok()) << uploads.status();
  absl::StatusOr<std::unique_ptr<trainer::WindowPredictor>> experiment =
      trainer::LoadLearnedPredictor(trained->best_dir, "ours-20v", 1, 1,
                                    /*zero_maps=*/false, *uploads);
  ASSERT_TRUE(experiment.ok()) << experiment.status();
  trainer::EvaluateOptions eval;
  eval.windows = windows;
  absl::StatusOr<trainer::EvaluationResult> expected =
      trainer::Evaluate(**experiment, {slice}, eval);
  ASSERT_TRUE(expected.ok()) << expected.status();
  ASSERT_EQ(expected->scenes.size(), 1u);

  // Served: publish, upload over gRPC, predict in metres.
  const std::string store = dir + "/store";
  ASSERT_TRUE(trainer::PublishModel(trained->best_dir, store, {}).ok());
  ServerOptions options;
  options.store_root = store;
  options.address = "127.0.0.1:0";
  options.metrics_address = "";
  options.drain_grace = absl::ZeroDuration();
  options.shutdown_timeout = absl::Seconds(5);
  auto server = Server::Create(std::move(options));
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel = grpc::CreateChannel((*server)->address(),
                                     grpc::InsecureChannelCredentials());
  auto admin = dcm::v1::SceneAdminService::NewStub(channel);
  auto predict = dcm::v1::PredictionService::NewStub(channel);

  absl::StatusOr<std::string> image =
      ReadFileToString(source.image_root + "/eth/reference.png");
  ASSERT_TRUE(image.ok());
  {
    auto context = Context(120);
    dcm::v1::UploadSceneResponse response;
    auto writer = admin->UploadScene(context.get(), &response);
    dcm::v1::UploadSceneChunk header;
    header.mutable_header()->set_scene("eth");
    const std::optional<std::array<double, 9>> world_from_pixel =
        trainer::WorldFromPixelOf(test);
    ASSERT_TRUE(world_from_pixel.has_value());
    for (double v : *world_from_pixel)
      header.mutable_header()->add_world_from_pixel(v);
    header.mutable_header()->set_image_bytes(
        static_cast<int64_t>(image->size()));
    ASSERT_TRUE(writer->Write(header));
    dcm::v1::UploadSceneChunk chunk;
    chunk.set_image(*image);
    ASSERT_TRUE(writer->Write(chunk));
    ASSERT_TRUE(writer->WritesDone());
    const grpc::Status s = writer->Finish();
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(response.width(), 640);
    EXPECT_EQ(response.height(), 480);
  }

  double ade_sum = 0, fde_sum = 0;
  int64_t agents = 0;
  for (const trainer::Window& w : slice_windows) {
    dcm::v1::PredictRequest request;
    request.set_scene("eth");
    request.set_units(dcm::v1::UNITS_METERS);
    request.set_num_samples(1);
    request.set_seed(3);
    for (size_t a = 0; a < w.agents.size(); ++a) {
      dcm::v1::AgentTrack* agent = request.add_agents();
      agent->set_id("agent-" + std::to_string(a));
      for (int t = 0; t < windows.obs_len; ++t) {
        dcm::v1::Point* p = agent->add_observed();
        p->set_x(w.agents[a].world[t].x);
        p->set_y(w.agents[a].world[t].y);
      }
    }
    dcm::v1::PredictResponse response;
    auto context = Context(20);
    const grpc::Status s = predict->Predict(context.get(), request, &response);
    ASSERT_TRUE(s.ok()) << s.error_message();
    ASSERT_EQ(response.units(), dcm::v1::UNITS_METERS);
    ASSERT_FALSE(response.fallback());
    ASSERT_EQ(response.agents_size(), static_cast<int>(w.agents.size()));
    for (size_t a = 0; a < w.agents.size(); ++a) {
      const dcm::v1::Trajectory& sample = response.agents(a).samples(0);
      ASSERT_EQ(sample.points_size(), windows.pred_len);
      double ade = 0;
      for (int t = 0; t < windows.pred_len; ++t) {
        const Point2& truth = w.agents[a].world[windows.obs_len + t];
        const double e = std::hypot(sample.points(t).x() - truth.x,
                                    sample.points(t).y() - truth.y);
        ade += e / windows.pred_len;
        if (t == windows.pred_len - 1) fde_sum += e;
      }
      ade_sum += ade;
      ++agents;
    }
  }
  const trainer::SceneErrors& want = expected->scenes[0];
  EXPECT_EQ(agents, want.metres.count);
  EXPECT_NEAR(ade_sum / agents, want.metres.ade, 1e-4);
  EXPECT_NEAR(fde_sum / agents, want.metres.fde, 1e-4);
  (*server)->Shutdown();
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace dcm::server
