// End-to-end tests of dcm-server: real gRPC on 127.0.0.1, real checkpoint
// stores in temporary directories, tiny untrained models published as the
// trainer publishes them. Most tests run dcm::server::Server in-process; the
// shutdown test runs the dcm-server binary and sends it SIGTERM.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "bench/server_process.h"
#include "common/file.h"
#include "common/shard.h"
#include "dcm/v1/dcm.grpc.pb.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "server/server.h"
#include "serving/engine.h"
#include "serving/model_manager.h"
#include "store/store.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/command.h"
#include "tests/testing/temp_dir.h"
#include "trainer/publish.h"

namespace dcm::server {
namespace {

namespace fs = std::filesystem;
using dcm::bench::ServerProcess;
using dcm::v1::PredictRequest;
using dcm::v1::PredictResponse;
using grpc::health::v1::HealthCheckRequest;
using grpc::health::v1::HealthCheckResponse;

std::string ServerBinary() { return dcm::testing::BinaryPath("dcm-server"); }

using TempDir = dcm::testing::TempDir;

// obs_len points per agent, inside the 64x80 / 64x64 scenes.
std::vector<std::vector<Point2>> Tracks(int agents, int obs_len) {
  std::vector<std::vector<Point2>> out;
  for (int a = 0; a < agents; ++a) {
    std::vector<Point2> t;
    for (int i = 0; i < obs_len; ++i)
      t.push_back({10 + 1.5 * i + 6 * a, 40 - 0.8 * i - 5 * a + 0.1 * i * i});
    out.push_back(t);
  }
  return out;
}

PredictRequest Request(const std::string& scene,
                       const std::vector<std::vector<Point2>>& tracks,
                       int num_samples = 1, uint64_t seed = 0) {
  PredictRequest r;
  r.set_scene(scene);
  r.set_num_samples(num_samples);
  r.set_seed(seed);
  for (size_t a = 0; a < tracks.size(); ++a) {
    dcm::v1::AgentTrack* agent = r.add_agents();
    agent->set_id("agent-" + std::to_string(a));
    for (const Point2& p : tracks[a]) {
      dcm::v1::Point* q = agent->add_observed();
      q->set_x(p.x);
      q->set_y(p.y);
    }
  }
  return r;
}

using dcm::testing::Context;

// Publishes a copy of map `index` of the tiny model in `model_dir` as scene
// `name` (64x64, like beta) for weights `weights_version`.
void PublishSceneCopy(const std::string& model_dir, const std::string& root,
                      const std::string& name, int index,
                      int64_t weights_version) {
  auto store = store::CheckpointStore::Create({.root = root});
  ASSERT_TRUE(store.ok()) << store.status();
  const nlohmann::json model =
      nlohmann::json::parse(*ReadFileToString(model_dir + "/model.json"));
  nlohmann::json scene = model["scenes"][index];
  scene["name"] = name;
  auto writer = (*store)->BeginVersion(store::Kind::kMap, name);
  ASSERT_TRUE(writer.ok()) << writer.status();
  fs::copy_file(model_dir + "/maps/" + std::to_string(index) + "/map.pt",
                (*writer)->dir() + "/map.pt");
  auto v = (*writer)->Commit({{"scene", scene},
                              {"weights_version", weights_version},
                              {"model_config", model["config"]}});
  ASSERT_TRUE(v.ok()) << v.status();
}

class ServerE2ETest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dcm::testing::UseOneTorchThread();
    models_ = new TempDir();
    dcm::testing::SaveTinyModel(ModelDir(1), 1);
    dcm::testing::SaveTinyModel(ModelDir(2), 2);
  }
  static void TearDownTestSuite() {
    delete models_;
    models_ = nullptr;
  }
  static std::string ModelDir(int seed) {
    return models_->path() + "/model" + std::to_string(seed);
  }

  void SetUp() override {
    store_ = tmp_.path() + "/store";
    Publish(1);
  }

  trainer::PublishedVersions Publish(int seed) {
    auto published = trainer::PublishModel(ModelDir(seed), store_, {});
    EXPECT_TRUE(published.ok()) << published.status();
    return published.ok() ? *published : trainer::PublishedVersions{};
  }

  ServerOptions Options() {
    ServerOptions o;
    o.store_root = store_;
    o.address = "127.0.0.1:0";
    o.metrics_address = "127.0.0.1:0";
    o.drain_grace = absl::ZeroDuration();
    o.shutdown_timeout = absl::Seconds(5);
    o.manager.poll_interval = absl::Seconds(1);
    return o;
  }

  void Start(ServerOptions o,
             std::shared_ptr<grpc::ChannelCredentials> credentials =
                 grpc::InsecureChannelCredentials()) {
    auto server = Server::Create(std::move(o));
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    channel_ = grpc::CreateChannel(server_->address(), credentials);
    predict_ = dcm::v1::PredictionService::NewStub(channel_);
    admin_ = dcm::v1::SceneAdminService::NewStub(channel_);
    health_ = grpc::health::v1::Health::NewStub(channel_);
  }
  void Start() { Start(Options()); }

  grpc::Status Predict(const PredictRequest& request, PredictResponse* response,
                       dcm::v1::PredictionService::Stub* stub = nullptr) {
    auto context = Context();
    return (stub != nullptr ? stub : predict_.get())
        ->Predict(context.get(), request, response);
  }

  // Scene `scene` of the store as a separate manager serves it (to predict
  // directly what the server should answer); null on failure.
  std::shared_ptr<const serving::Servable> DirectServable(
      const std::string& scene) {
    serving::ManagerOptions mo;
    mo.store_root = store_;
    mo.use_inotify = false;
    mo.poll_interval = absl::ZeroDuration();
    auto manager = serving::ModelManager::Create(mo);
    EXPECT_TRUE(manager.ok()) << manager.status();
    if (!manager.ok() || !(*manager)->Start().ok()) return nullptr;
    auto servable = (*manager)->Acquire(scene);
    EXPECT_TRUE(servable.ok()) << servable.status();
    return servable.ok() ? *servable : nullptr;
  }

  int ObsLen() {
    dcm::v1::GetStatusResponse status;
    auto context = Context();
    EXPECT_TRUE(
        predict_->GetStatus(context.get(), dcm::v1::GetStatusRequest(), &status)
            .ok());
    return status.obs_len();
  }

  dcm::v1::ReloadResponse Reload() {
    dcm::v1::ReloadResponse response;
    auto context = Context();
    const grpc::Status s =
        admin_->Reload(context.get(), dcm::v1::ReloadRequest(), &response);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return response;
  }

  HealthCheckResponse::ServingStatus Health(const std::string& service,
                                            grpc::StatusCode* code = nullptr) {
    HealthCheckRequest request;
    request.set_service(service);
    HealthCheckResponse response;
    auto context = Context(5);
    const grpc::Status s = health_->Check(context.get(), request, &response);
    if (code != nullptr) *code = s.error_code();
    return response.status();
  }

  // Polls Predict on `scene` until weights_version == `weights` (or 20 s).
  PredictResponse WaitForWeights(const std::string& scene, int64_t weights) {
    const PredictRequest request = Request(scene, Tracks(2, ObsLen()));
    PredictResponse response;
    const absl::Time until = absl::Now() + absl::Seconds(20);
    while (absl::Now() < until) {
      response.Clear();
      if (Predict(request, &response).ok() &&
          response.weights_version() == weights)
        break;
      absl::SleepFor(absl::Milliseconds(5));
    }
    return response;
  }

  static TempDir* models_;
  TempDir tmp_;
  std::string store_;
  std::unique_ptr<Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<dcm::v1::PredictionService::Stub> predict_;
  std::unique_ptr<dcm::v1::SceneAdminService::Stub> admin_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

TempDir* ServerE2ETest::models_ = nullptr;

TEST_F(ServerE2ETest, PredictionOverRpcEqualsPredictWindowsOnTheSameCheckpoint) {
  Start();
  const int obs_len = ObsLen();
  ASSERT_GT(obs_len, 1);
  const auto tracks = Tracks(3, obs_len);
  PredictResponse response;
  const grpc::Status s = Predict(Request("alpha", tracks, 4, 42), &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(response.weights_version(), 1);
  EXPECT_EQ(response.map_version(), 1);
  EXPECT_FALSE(response.fallback());
  EXPECT_EQ(response.predictor(), "deep-context-maps");
  EXPECT_EQ(response.units(), dcm::v1::UNITS_PIXELS);
  EXPECT_FALSE(response.request_id().empty());
  ASSERT_EQ(response.agents_size(), 3);

  // The same checkpoint loaded by a separate manager, predicted directly.
  const auto servable = DirectServable("alpha");
  ASSERT_NE(servable, nullptr);
  serving::WindowInput input;
  input.servable = servable;
  input.observed = tracks;
  input.num_samples = 4;
  input.seed = 42;
  const serving::WindowInput* inputs[] = {&input};
  auto direct = serving::PredictWindows(inputs);
  ASSERT_TRUE(direct.ok()) << direct.status();
  const serving::WindowSamples& expected = (*direct)[0];
  const int pred_len = response.pred_len();
  ASSERT_EQ(static_cast<int>(expected.size()), 4);
  for (int b = 0; b < 3; ++b) {
    EXPECT_EQ(response.agents(b).id(), "agent-" + std::to_string(b));
    ASSERT_EQ(response.agents(b).samples_size(), 4);
    for (int k = 0; k < 4; ++k) {
      ASSERT_EQ(response.agents(b).samples(k).points_size(), pred_len);
      for (int t = 0; t < pred_len; ++t) {
        EXPECT_NEAR(response.agents(b).samples(k).points(t).x(),
                    expected[k][b][t].x, 1e-4);
        EXPECT_NEAR(response.agents(b).samples(k).points(t).y(),
                    expected[k][b][t].y, 1e-4);
      }
    }
  }

  // The same request in metres (alpha: x_m = 0.05 px + 1, y_m = 0.05 py + 2)
  // answers in metres with the same trajectories.
  PredictRequest meters = Request("alpha", tracks, 4, 42);
  meters.set_units(dcm::v1::UNITS_METERS);
  for (auto& agent : *meters.mutable_agents()) {
    for (auto& p : *agent.mutable_observed()) {
      p.set_x(0.05 * p.x() + 1);
      p.set_y(0.05 * p.y() + 2);
    }
  }
  PredictResponse in_meters;
  ASSERT_TRUE(Predict(meters, &in_meters).ok());
  EXPECT_EQ(in_meters.units(), dcm::v1::UNITS_METERS);
  for (int b = 0; b < 3; ++b) {
    for (int t = 0; t < pred_len; ++t) {
      EXPECT_NEAR(in_meters.agents(b).samples(0).points(t).x(),
                  0.05 * expected[0][b][t].x + 1, 1e-4);
      EXPECT_NEAR(in_meters.agents(b).samples(0).points(t).y(),
                  0.05 * expected[0][b][t].y + 2, 1e-4);
    }
  }
}

// num_samples = the server's cap (20): every agent gets 20 different
// trajectories (one batched forward over the samples; the noise reaches the
// output), and a second call with the same seed repeats them exactly.
TEST_F(ServerE2ETest, TwentySamplesAreTwentyDistinctTrajectoriesPerAgent) {
  Start();
  const auto tracks = Tracks(3, ObsLen());
  PredictResponse a, b;
  ASSERT_TRUE(Predict(Request("alpha", tracks, 20, 5), &a).ok());
  ASSERT_TRUE(Predict(Request("alpha", tracks, 20, 5), &b).ok());
  ASSERT_EQ(a.agents_size(), 3);
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(a.agents(i).samples_size(), 20);
    for (int k = 0; k < 20; ++k) {
      const auto& sk = a.agents(i).samples(k);
      for (int m = 0; m < k; ++m) {
        const auto& sm = a.agents(i).samples(m);
        double gap = 0;
        for (int t = 0; t < sk.points_size(); ++t) {
          gap = std::max(gap, std::hypot(sk.points(t).x() - sm.points(t).x(),
                                         sk.points(t).y() - sm.points(t).y()));
        }
        EXPECT_GT(gap, 1e-6) << "agent " << i << " samples " << m << ", " << k;
      }
      for (int t = 0; t < sk.points_size(); ++t) {
        EXPECT_EQ(sk.points(t).x(), b.agents(i).samples(k).points(t).x());
        EXPECT_EQ(sk.points(t).y(), b.agents(i).samples(k).points(t).y());
      }
    }
  }
}

// walkable_candidates: the server returns what PredictWindows selects of
// that many draws (distinct samples per agent), and refuses it for weights
// without a decoded map, naming the field.
TEST_F(ServerE2ETest, WalkableCandidatesSelectOnTheMapAndNeedOne) {
  Start();
  const auto tracks = Tracks(3, ObsLen());
  PredictRequest request = Request("alpha", tracks, 5, 7);
  request.set_walkable_candidates(40);
  PredictResponse response;
  const grpc::Status s = Predict(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();

  const auto servable = DirectServable("alpha");
  ASSERT_NE(servable, nullptr);
  const serving::WindowInput input{servable, tracks, 5, 7, 40};
  const serving::WindowInput* inputs[] = {&input};
  auto direct = serving::PredictWindows(inputs);
  ASSERT_TRUE(direct.ok()) << direct.status();
  const serving::WindowSamples& expected = (*direct)[0];
  ASSERT_EQ(response.agents_size(), 3);
  for (int b = 0; b < 3; ++b) {
    ASSERT_EQ(response.agents(b).samples_size(), 5);
    for (int k = 0; k < 5; ++k) {
      const auto& sk = response.agents(b).samples(k);
      for (int t = 0; t < sk.points_size(); ++t) {
        EXPECT_NEAR(sk.points(t).x(), expected[k][b][t].x, 1e-4);
        EXPECT_NEAR(sk.points(t).y(), expected[k][b][t].y, 1e-4);
      }
      for (int m = 0; m < k; ++m) {
        const auto& sm = response.agents(b).samples(m);
        double gap = 0;
        for (int t = 0; t < sk.points_size(); ++t) {
          gap = std::max(gap, std::hypot(sk.points(t).x() - sm.points(t).x(),
                                         sk.points(t).y() - sm.points(t).y()));
        }
        EXPECT_GT(gap, 1e-6) << "agent " << b << " samples " << m << ", " << k;
      }
    }
  }

  // A server whose weights were trained without labels has no walkable
  // ground to select on.
  const std::string model = tmp_.path() + "/no_labels";
  dcm::testing::SaveTinyModel(model, 3, /*use_labels=*/false);
  ServerOptions o = Options();
  o.store_root = tmp_.path() + "/no_labels_store";
  ASSERT_TRUE(trainer::PublishModel(model, o.store_root, {}).ok());
  Start(o);
  PredictResponse refused;
  const grpc::Status r = Predict(request, &refused);
  EXPECT_EQ(r.error_code(), grpc::StatusCode::FAILED_PRECONDITION)
      << r.error_message();
  EXPECT_TRUE(absl::StartsWith(r.error_message(), "walkable_candidates: "))
      << r.error_message();
  request.set_walkable_candidates(0);
  EXPECT_TRUE(Predict(request, &refused).ok());
}

TEST_F(ServerE2ETest, PublishedV2IsServedAndResponsesSayV2) {
  Start();
  PredictResponse v1;
  ASSERT_TRUE(Predict(Request("alpha", Tracks(2, ObsLen()), 1, 7), &v1).ok());
  EXPECT_EQ(v1.weights_version(), 1);
  const absl::Time published_at = absl::Now();
  const trainer::PublishedVersions v2 = Publish(2);
  ASSERT_EQ(v2.weights, 2);
  // No Reload call: the watcher must notice by itself.
  const PredictResponse alpha = WaitForWeights("alpha", 2);
  const absl::Duration took = absl::Now() - published_at;
  EXPECT_EQ(alpha.weights_version(), 2);
  EXPECT_EQ(alpha.map_version(), v2.maps.at("alpha"));
  const PredictResponse beta = WaitForWeights("beta", 2);
  EXPECT_EQ(beta.weights_version(), 2);
  EXPECT_EQ(beta.map_version(), v2.maps.at("beta"));
  std::printf("publish -> first v2 response: %.0f ms\n",
              absl::ToDoubleMilliseconds(took));

  // Rollback pins the previous map; PinVersion 0 follows the newest again.
  dcm::v1::RollbackRequest rollback;
  rollback.set_scene("alpha");
  dcm::v1::RollbackResponse rolled;
  auto context = Context();
  ASSERT_TRUE(admin_->Rollback(context.get(), rollback, &rolled).ok());
  PredictResponse after;
  ASSERT_TRUE(Predict(Request("alpha", Tracks(2, ObsLen())), &after).ok());
  EXPECT_EQ(after.weights_version(), 1);
  EXPECT_EQ(after.map_version(), 1);
  dcm::v1::PinVersionRequest unpin;
  unpin.set_scene("alpha");
  dcm::v1::PinVersionResponse pinned;
  context = Context();
  ASSERT_TRUE(admin_->PinVersion(context.get(), unpin, &pinned).ok());
  ASSERT_TRUE(Predict(Request("alpha", Tracks(2, ObsLen())), &after).ok());
  EXPECT_EQ(after.weights_version(), 2);
  // A request may pin an older loaded version itself.
  PredictRequest old = Request("alpha", Tracks(2, ObsLen()));
  old.set_map_version(1);
  ASSERT_TRUE(Predict(old, &after).ok());
  EXPECT_EQ(after.map_version(), 1);
  EXPECT_EQ(after.weights_version(), 1);
}

// Copies `from` (a version directory) to `series_dir/version` through a
// directory outside the store (one rename, as a careless copy tool would
// publish), after `mutate` ran on the copy.
void PublishBrokenCopy(const std::string& from, const std::string& series_dir,
                       int64_t version,
                       const std::function<void(const std::string&)>& mutate) {
  TempDir scratch;
  const std::string copy = scratch.path() + "/v";
  fs::copy(from, copy, fs::copy_options::recursive);
  const std::string manifest_path = copy + "/manifest.json";
  nlohmann::json manifest =
      nlohmann::json::parse(*ReadFileToString(manifest_path));
  manifest["version"] = version;
  std::ofstream(manifest_path) << manifest.dump(2);
  mutate(copy);
  fs::rename(copy, series_dir + "/" + std::to_string(version));
}

TEST_F(ServerE2ETest, BrokenVersionsAreNeverServedWhileTheOldOneKeepsServing) {
  Start();
  const int obs_len = ObsLen();
  const std::string alpha = store_ + "/maps/alpha";
  const auto expect_v1_serves = [&](const std::string& what) {
    PredictResponse r;
    const grpc::Status s = Predict(Request("alpha", Tracks(2, obs_len)), &r);
    EXPECT_TRUE(s.ok()) << what << ": " << s.error_message();
    EXPECT_EQ(r.map_version(), 1) << what;
    EXPECT_EQ(r.weights_version(), 1) << what;
  };
  // Whether the watcher refused it first or our Reload does, it is never
  // loaded and v1 keeps serving.
  const auto expect_refused = [&](const std::string& name) {
    const dcm::v1::ReloadResponse reload = Reload();
    EXPECT_EQ(std::count(reload.loaded().begin(), reload.loaded().end(), name),
              0)
        << name;
    expect_v1_serves(name);
  };

  // Truncated map file.
  PublishBrokenCopy(alpha + "/1", alpha, 2, [](const std::string& dir) {
    fs::resize_file(dir + "/map.pt", fs::file_size(dir + "/map.pt") / 2);
  });
  expect_refused("maps/alpha/2");
  // Same size, one byte changed: the checksum differs.
  PublishBrokenCopy(alpha + "/1", alpha, 3, [](const std::string& dir) {
    std::fstream f(dir + "/map.pt", std::ios::in | std::ios::out |
                                        std::ios::binary);
    f.seekp(static_cast<std::streamoff>(fs::file_size(dir + "/map.pt") - 9));
    f.put('\x5a');
  });
  expect_refused("maps/alpha/3");
  // A correctly committed version whose tensor has the wrong shape.
  {
    auto store = store::CheckpointStore::Create({.root = store_});
    ASSERT_TRUE(store.ok());
    auto writer = (*store)->BeginVersion(store::Kind::kMap, "alpha");
    ASSERT_TRUE(writer.ok());
    dcm::testing::WriteZeroMap((*writer)->dir() + "/map.pt", 2, 10, 12);
    const nlohmann::json manifest = nlohmann::json::parse(
        *ReadFileToString(alpha + "/1/manifest.json"));
    auto v = (*writer)->Commit(manifest["metadata"]);
    ASSERT_TRUE(v.ok()) << v.status();
    ASSERT_EQ(*v, 4);
  }
  expect_refused("maps/alpha/4");
  // No manifest.
  PublishBrokenCopy(alpha + "/1", alpha, 5, [](const std::string& dir) {
    fs::remove(dir + "/manifest.json");
  });
  expect_refused("maps/alpha/5");
  // Truncated weights.
  PublishBrokenCopy(store_ + "/weights/1", store_ + "/weights", 2,
                    [](const std::string& dir) {
                      fs::resize_file(dir + "/generator.pt", 10);
                    });
  expect_refused("weights/2");
  // A killed trainer's staging directory: ignored entirely.
  const std::string staging = store_ + "/.staging/map-alpha-99999-abcdef";
  fs::create_directories(staging);
  fs::copy(alpha + "/1/map.pt", staging + "/map.pt");
  const dcm::v1::ReloadResponse reload = Reload();
  EXPECT_TRUE(reload.loaded().empty());
  expect_v1_serves("staging");

  // The failures show in the status call and the metrics.
  dcm::v1::GetStatusResponse status;
  auto context = Context();
  ASSERT_TRUE(predict_
                  ->GetStatus(context.get(), dcm::v1::GetStatusRequest(),
                              &status)
                  .ok());
  EXPECT_GE(status.reloads_failed(), 5);
  EXPECT_FALSE(status.last_reload_error().empty());
  int refused = 0;
  for (const auto& scene : status.scenes()) {
    if (scene.scene() != "alpha") continue;
    EXPECT_EQ(scene.serving_map_version(), 1);
    for (const auto& v : scene.map_versions())
      if (!v.error().empty()) ++refused;
  }
  EXPECT_GE(refused, 3);
}

TEST_F(ServerE2ETest, ReloadsUnderConcurrentLoadLoseNoRequest) {
  Start();
  const int obs_len = ObsLen();
  std::atomic<bool> stop{false};
  std::atomic<int> ok{0};
  std::mutex mu;
  std::map<std::string, int> errors;
  std::set<int64_t> versions_seen;
  std::vector<std::thread> clients;
  for (int c = 0; c < 4; ++c) {
    clients.emplace_back([&, c] {
      auto stub = dcm::v1::PredictionService::NewStub(channel_);
      const PredictRequest request =
          Request(c % 2 == 0 ? "alpha" : "beta", Tracks(1 + c, obs_len));
      while (!stop.load()) {
        PredictResponse response;
        const grpc::Status s = Predict(request, &response, stub.get());
        std::lock_guard<std::mutex> lock(mu);
        if (s.ok()) {
          ++ok;
          versions_seen.insert(response.weights_version());
        } else {
          ++errors[absl::StrCat(s.error_code(), ": ", s.error_message())];
        }
      }
    });
  }
  absl::SleepFor(absl::Milliseconds(100));
  Publish(2);
  absl::SleepFor(absl::Milliseconds(200));
  Publish(1);
  const PredictResponse last = WaitForWeights("beta", 3);
  EXPECT_EQ(WaitForWeights("alpha", 3).weights_version(), 3);
  absl::SleepFor(absl::Milliseconds(100));
  stop.store(true);
  for (auto& t : clients) t.join();
  EXPECT_EQ(last.weights_version(), 3);
  EXPECT_TRUE(errors.empty()) << errors.begin()->first;
  EXPECT_GT(ok.load(), 20);
  EXPECT_TRUE(versions_seen.count(1) && versions_seen.count(3));
}

TEST_F(ServerE2ETest, UploadedSceneIsPredictableAtOnce) {
  Start();
  const std::string png = dcm::testing::RandomPngBytes(64, 96);
  auto context = Context(60);
  dcm::v1::UploadSceneResponse response;
  auto writer = admin_->UploadScene(context.get(), &response);
  dcm::v1::UploadSceneChunk header;
  header.mutable_header()->set_scene("gamma");
  for (double v : {0.05, 0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0})
    header.mutable_header()->add_world_from_pixel(v);
  header.mutable_header()->set_image_bytes(static_cast<int64_t>(png.size()));
  ASSERT_TRUE(writer->Write(header));
  for (size_t at = 0; at < png.size(); at += 1000) {  // several chunks
    dcm::v1::UploadSceneChunk chunk;
    chunk.set_image(png.substr(at, 1000));
    ASSERT_TRUE(writer->Write(chunk));
  }
  ASSERT_TRUE(writer->WritesDone());
  const grpc::Status s = writer->Finish();
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(response.scene(), "gamma");
  EXPECT_EQ(response.height(), 64);
  EXPECT_EQ(response.width(), 96);
  EXPECT_GE(response.map_version(), 1);

  PredictResponse prediction;
  const grpc::Status p =
      Predict(Request("gamma", Tracks(2, ObsLen())), &prediction);
  ASSERT_TRUE(p.ok()) << p.error_message();
  EXPECT_EQ(prediction.map_version(), response.map_version());
  EXPECT_EQ(prediction.weights_version(), response.weights_version());
  EXPECT_EQ(Health("scene/gamma"), HealthCheckResponse::SERVING);
}

struct BadCase {
  std::string name;
  std::function<void(PredictRequest*)> mutate;
  grpc::StatusCode code;
  std::string message_prefix;
};

TEST_F(ServerE2ETest, EveryBadPredictionInputGetsItsCodeAndNamesTheField) {
  ServerOptions o = Options();
  o.limits.max_agents = 4;
  o.limits.max_samples = 5;
  Start(o);
  const int obs_len = ObsLen();
  const std::vector<BadCase> cases = {
      {"wrong point count",
       [](PredictRequest* r) {
         r->mutable_agents(1)->mutable_observed()->RemoveLast();
       },
       grpc::StatusCode::INVALID_ARGUMENT,
       absl::StrCat("agents[1].observed: expected ", obs_len, " points, got ",
                    obs_len - 1)},
      {"NaN",
       [](PredictRequest* r) {
         r->mutable_agents(0)->mutable_observed(2)->set_x(std::nan(""));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "agents[0].observed[2]: "},
      {"infinite",
       [](PredictRequest* r) {
         r->mutable_agents(2)->mutable_observed(0)->set_y(INFINITY);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "agents[2].observed[0]: "},
      {"far outside",
       [](PredictRequest* r) {
         r->mutable_agents(1)->mutable_observed(3)->set_x(1000);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "agents[1].observed[3]: "},
      {"too many agents",
       [](PredictRequest* r) {
         for (int i = 0; i < 2; ++i) {
           auto* a = r->add_agents();
           *a = r->agents(0);
           a->set_id("extra" + std::to_string(i));
         }
       },
       grpc::StatusCode::INVALID_ARGUMENT, "agents: 5 agents, at most 4"},
      {"no agents", [](PredictRequest* r) { r->clear_agents(); },
       grpc::StatusCode::INVALID_ARGUMENT, "agents: "},
      {"duplicate id",
       [](PredictRequest* r) { r->mutable_agents(2)->set_id("agent-0"); },
       grpc::StatusCode::INVALID_ARGUMENT, "agents[2].id: "},
      {"empty id", [](PredictRequest* r) { r->mutable_agents(1)->set_id(""); },
       grpc::StatusCode::INVALID_ARGUMENT, "agents[1].id: empty"},
      {"num_samples too large",
       [](PredictRequest* r) { r->set_num_samples(6); },
       grpc::StatusCode::INVALID_ARGUMENT, "num_samples: 6 is out of range"},
      {"num_samples negative",
       [](PredictRequest* r) { r->set_num_samples(-1); },
       grpc::StatusCode::INVALID_ARGUMENT, "num_samples: "},
      {"walkable_candidates negative",
       [](PredictRequest* r) { r->set_walkable_candidates(-3); },
       grpc::StatusCode::INVALID_ARGUMENT, "walkable_candidates: -3 is out"},
      {"walkable_candidates too large",
       [](PredictRequest* r) { r->set_walkable_candidates(101); },
       grpc::StatusCode::INVALID_ARGUMENT,
       "walkable_candidates: 101 is out of range 0..100"},
      {"bad units",
       [](PredictRequest* r) { r->set_units(static_cast<dcm::v1::Units>(9)); },
       grpc::StatusCode::INVALID_ARGUMENT, "units: "},
      {"metres without homography",
       [](PredictRequest* r) {
         r->set_scene("beta");
         r->set_units(dcm::v1::UNITS_METERS);
       },
       grpc::StatusCode::FAILED_PRECONDITION, "units: "},
      {"no scene", [](PredictRequest* r) { r->set_scene(""); },
       grpc::StatusCode::INVALID_ARGUMENT, "scene: "},
      {"unknown scene", [](PredictRequest* r) { r->set_scene("nowhere"); },
       grpc::StatusCode::NOT_FOUND, ""},
      {"version not loaded",
       [](PredictRequest* r) { r->set_map_version(77); },
       grpc::StatusCode::NOT_FOUND, ""},
  };
  for (const BadCase& c : cases) {
    PredictRequest request = Request("alpha", Tracks(3, obs_len));
    c.mutate(&request);
    PredictResponse response;
    const grpc::Status s = Predict(request, &response);
    EXPECT_EQ(s.error_code(), c.code) << c.name << ": " << s.error_message();
    EXPECT_TRUE(absl::StartsWith(s.error_message(), c.message_prefix))
        << c.name << ": " << s.error_message();
  }
  // The counters by code saw them.
  dcm::v1::GetStatusResponse status;
  auto context = Context();
  ASSERT_TRUE(predict_
                  ->GetStatus(context.get(), dcm::v1::GetStatusRequest(),
                              &status)
                  .ok());
  std::map<std::string, int64_t> by_code;
  for (const auto& c : status.requests_by_code()) by_code[c.name()] = c.value();
  EXPECT_GE(by_code["INVALID_ARGUMENT"], 12);
  EXPECT_GE(by_code["NOT_FOUND"], 2);
}

// Sends `chunks` as one UploadScene call and returns the status.
grpc::Status Upload(dcm::v1::SceneAdminService::Stub* admin,
                    const std::vector<dcm::v1::UploadSceneChunk>& chunks,
                    const std::string& token = "") {
  auto context = Context(60);
  if (!token.empty()) context->AddMetadata("authorization", "Bearer " + token);
  dcm::v1::UploadSceneResponse response;
  auto writer = admin->UploadScene(context.get(), &response);
  for (const auto& chunk : chunks)
    if (!writer->Write(chunk)) break;
  writer->WritesDone();
  return writer->Finish();
}

dcm::v1::UploadSceneChunk HeaderChunk(const std::string& scene,
                                      int64_t image_bytes) {
  dcm::v1::UploadSceneChunk c;
  c.mutable_header()->set_scene(scene);
  c.mutable_header()->set_scale(10);
  c.mutable_header()->set_image_bytes(image_bytes);
  return c;
}
dcm::v1::UploadSceneChunk ImageChunk(const std::string& bytes) {
  dcm::v1::UploadSceneChunk c;
  c.set_image(bytes);
  return c;
}

TEST_F(ServerE2ETest, MalformedAndOversizedUploadsAreRefusedNamingTheField) {
  ServerOptions o = Options();
  o.max_upload_bytes = 50000;
  Start(o);
  const std::string png = dcm::testing::RandomPngBytes(64, 64);
  ASSERT_LT(png.size(), 50000u);
  const int64_t n = static_cast<int64_t>(png.size());
  struct Case {
    std::string name;
    std::vector<dcm::v1::UploadSceneChunk> chunks;
    std::string prefix;
  };
  const std::vector<Case> cases = {
      {"no chunk", {}, "chunks[0]: "},
      {"image before header", {ImageChunk(png), HeaderChunk("delta", n)},
       "chunks[0]: "},
      {"header twice",
       {HeaderChunk("delta", n), HeaderChunk("delta", n), ImageChunk(png)},
       "chunks[1].header: "},
      {"fewer bytes than announced",
       {HeaderChunk("delta", n), ImageChunk(png.substr(0, n - 10))},
       "image: received "},
      {"more bytes than announced",
       {HeaderChunk("delta", n - 10), ImageChunk(png)},
       "chunks[1].image: "},
      {"over --max-upload-bytes", {HeaderChunk("delta", 60000)},
       "header.image_bytes: "},
      {"bad scene name", {HeaderChunk("Bad/Name", n), ImageChunk(png)},
       "header.scene: "},
      {"bad homography",
       {[&] {
          auto c = HeaderChunk("delta", n);
          c.mutable_header()->add_world_from_pixel(1);
          return c;
        }(),
        ImageChunk(png)},
       "header.world_from_pixel: "},
      {"empty chunk", {HeaderChunk("delta", n), dcm::v1::UploadSceneChunk()},
       "chunks[1]: "},
  };
  for (const Case& c : cases) {
    const grpc::Status s = Upload(admin_.get(), c.chunks);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << c.name << ": " << s.error_message();
    EXPECT_TRUE(absl::StartsWith(s.error_message(), c.prefix))
        << c.name << ": " << s.error_message();
  }
  // Undecodable image bytes: refused by the core, naming the image.
  const grpc::Status garbage = Upload(
      admin_.get(), {HeaderChunk("delta", 100), ImageChunk(std::string(100, 'x'))});
  EXPECT_EQ(garbage.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
      << garbage.error_message();
  // Nothing reached the store.
  EXPECT_FALSE(fs::exists(store_ + "/maps/delta"));
}

TEST_F(ServerE2ETest, FallbackAnswersUnknownScenesWithConstantVelocity) {
  ServerOptions o = Options();
  o.fallback = true;
  Start(o);
  const int obs_len = ObsLen();
  PredictRequest request = Request("unknown-plaza", Tracks(2, obs_len), 3);
  request.set_units(dcm::v1::UNITS_METERS);
  PredictResponse response;
  const grpc::Status s = Predict(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_TRUE(response.fallback());
  EXPECT_EQ(response.predictor(), "constant-velocity");
  EXPECT_EQ(response.weights_version(), 0);
  EXPECT_EQ(response.units(), dcm::v1::UNITS_METERS);
  ASSERT_EQ(response.agents_size(), 2);
  const auto& obs = request.agents(1).observed();
  const double vx = obs[obs_len - 1].x() - obs[obs_len - 2].x();
  const double vy = obs[obs_len - 1].y() - obs[obs_len - 2].y();
  ASSERT_EQ(response.agents(1).samples_size(), 3);
  const auto& first = response.agents(1).samples(2).points(0);
  EXPECT_NEAR(first.x(), obs[obs_len - 1].x() + vx, 1e-9);
  EXPECT_NEAR(first.y(), obs[obs_len - 1].y() + vy, 1e-9);
  // Known scenes still get the model.
  ASSERT_TRUE(Predict(Request("alpha", Tracks(2, obs_len)), &response).ok());
  EXPECT_FALSE(response.fallback());
}

TEST_F(ServerE2ETest, PredictStreamAnswersEveryStepLikePredict) {
  Start();
  const int obs_len = ObsLen();
  const auto tracks = Tracks(2, obs_len);
  auto context = Context();
  auto stream = predict_->PredictStream(context.get());
  for (int t = 0; t < obs_len; ++t) {
    dcm::v1::StreamStep step;
    if (t == 0) step.set_scene("alpha");
    step.set_seed(5);
    step.set_num_samples(2);
    step.set_walkable_candidates(12);
    for (int a = 0; a < 2; ++a) {
      auto* o = step.add_agents();
      o->set_id("agent-" + std::to_string(a));
      o->mutable_position()->set_x(tracks[a][t].x);
      o->mutable_position()->set_y(tracks[a][t].y);
    }
    ASSERT_TRUE(stream->Write(step));
    dcm::v1::StreamPrediction answer;
    ASSERT_TRUE(stream->Read(&answer));
    EXPECT_EQ(answer.step(), t);
    EXPECT_EQ(answer.prediction().agents_size(), t + 1 < obs_len ? 0 : 2);
    if (t + 1 == obs_len) {
      PredictRequest request = Request("alpha", tracks, 2, 5);
      request.set_walkable_candidates(12);
      PredictResponse direct;
      ASSERT_TRUE(Predict(request, &direct).ok());
      for (int a = 0; a < 2; ++a) {
        for (int k = 0; k < 2; ++k) {
          const auto& x = answer.prediction().agents(a).samples(k);
          const auto& y = direct.agents(a).samples(k);
          ASSERT_EQ(x.points_size(), y.points_size());
          for (int i = 0; i < x.points_size(); ++i) {
            EXPECT_NEAR(x.points(i).x(), y.points(i).x(), 1e-4);
            EXPECT_NEAR(x.points(i).y(), y.points(i).y(), 1e-4);
          }
        }
      }
    }
  }
  // A bad step ends the stream with Predict's status.
  dcm::v1::StreamStep bad;
  auto* o = bad.add_agents();
  o->set_id("x");
  o->mutable_position()->set_x(NAN);
  ASSERT_TRUE(stream->Write(bad));
  dcm::v1::StreamPrediction answer;
  EXPECT_FALSE(stream->Read(&answer));
  const grpc::Status s = stream->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(absl::StartsWith(s.error_message(), "agents[0].position: "))
      << s.error_message();
}

TEST_F(ServerE2ETest, AdminCallsNeedTheToken) {
  ServerOptions o = Options();
  o.admin_token = "tok-e2e";
  Start(o);
  dcm::v1::ListScenesResponse scenes;
  auto context = Context();
  EXPECT_EQ(admin_->ListScenes(context.get(), {}, &scenes).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  context = Context();
  context->AddMetadata("authorization", "Bearer tok-wrong");
  EXPECT_EQ(admin_->ListScenes(context.get(), {}, &scenes).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  dcm::v1::ReloadResponse reload;
  context = Context();
  EXPECT_EQ(admin_->Reload(context.get(), {}, &reload).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Upload(admin_.get(), {HeaderChunk("delta", 10)}, "nope").error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  context = Context();
  context->AddMetadata("authorization", "Bearer tok-e2e");
  ASSERT_TRUE(admin_->ListScenes(context.get(), {}, &scenes).ok());
  EXPECT_EQ(scenes.scenes_size(), 2);
  // Predictions need no token.
  PredictResponse response;
  EXPECT_TRUE(Predict(Request("alpha", Tracks(1, ObsLen())), &response).ok());
}

TEST_F(ServerE2ETest, MetricsPassPromtoolAndHealthNamesEveryScene) {
  if (!fs::exists("/usr/bin/promtool")) GTEST_SKIP() << "no promtool";
  Start();
  PredictResponse response;
  ASSERT_TRUE(Predict(Request("alpha", Tracks(2, ObsLen())), &response).ok());
  Predict(Request("nowhere", Tracks(2, ObsLen())), &response);
  ASSERT_GT(server_->metrics_port(), 0);
  const std::string url =
      absl::StrCat("http://127.0.0.1:", server_->metrics_port(), "/metrics");
  const auto body = dcm::testing::RunCommand("curl -sf " + url);
  ASSERT_EQ(body.exit_code, 0) << body.err;
  for (const char* family :
       {"dcm_stage_seconds_bucket", "dcm_requests_total", "dcm_reloads_total",
        "dcm_reload_seconds", "dcm_resident_bytes", "dcm_loaded_tensor_bytes",
        "dcm_scenes_serving 2", "dcm_queue_depth", "dcm_batch_agents"}) {
    EXPECT_TRUE(absl::StrContains(body.out, family)) << family;
  }
  EXPECT_TRUE(absl::StrContains(body.out, "stage=\"inference\""));
  EXPECT_TRUE(absl::StrContains(body.out, "code=\"NOT_FOUND\""));
  const auto check = dcm::testing::RunCommand(
      "curl -sf " + url + " | /usr/bin/promtool check metrics");
  EXPECT_EQ(check.exit_code, 0) << check.out << check.err;

  EXPECT_EQ(Health(""), HealthCheckResponse::SERVING);
  EXPECT_EQ(Health("dcm.v1.PredictionService"), HealthCheckResponse::SERVING);
  EXPECT_EQ(Health("scene/alpha"), HealthCheckResponse::SERVING);
  EXPECT_EQ(Health("scene/beta"), HealthCheckResponse::SERVING);
  grpc::StatusCode code;
  Health("scene/nowhere", &code);
  EXPECT_EQ(code, grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServerE2ETest, TlsAndMutualTls) {
  if (!fs::exists("/usr/bin/openssl")) GTEST_SKIP() << "no openssl";
  const std::string dir = tmp_.path();
  const auto make_cert = [&](const std::string& name) {
    const auto r = dcm::testing::RunCommand(absl::StrCat(
        "/usr/bin/openssl req -x509 -newkey rsa:2048 -nodes -days 1 -keyout ",
        dir, "/", name, ".key -out ", dir, "/", name,
        ".crt -subj /CN=localhost -addext "
        "subjectAltName=DNS:localhost,IP:127.0.0.1"));
    ASSERT_EQ(r.exit_code, 0) << r.err;
  };
  make_cert("server");
  make_cert("client");
  const std::string server_crt = *ReadFileToString(dir + "/server.crt");
  const std::string client_crt = *ReadFileToString(dir + "/client.crt");
  const std::string client_key = *ReadFileToString(dir + "/client.key");

  ServerOptions o = Options();
  o.tls_cert_file = dir + "/server.crt";
  o.tls_key_file = dir + "/server.key";
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = server_crt;
  Start(o, grpc::SslCredentials(ssl));
  PredictResponse response;
  const auto request = Request("alpha", Tracks(1, ObsLen()));
  grpc::Status s = Predict(request, &response);
  EXPECT_TRUE(s.ok()) << s.error_message();
  auto plain = dcm::v1::PredictionService::NewStub(grpc::CreateChannel(
      server_->address(), grpc::InsecureChannelCredentials()));
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(2));
    EXPECT_FALSE(plain->Predict(&context, request, &response).ok());
  }
  server_->Shutdown();

  // mTLS: the client must present a certificate signed by the client CA
  // (here the self-signed client certificate is its own CA).
  o.tls_client_ca_file = dir + "/client.crt";
  ssl.pem_cert_chain = client_crt;
  ssl.pem_private_key = client_key;
  Start(o, grpc::SslCredentials(ssl));
  s = Predict(request, &response);
  EXPECT_TRUE(s.ok()) << s.error_message();
  grpc::SslCredentialsOptions no_cert;
  no_cert.pem_root_certs = server_crt;
  auto anonymous = dcm::v1::PredictionService::NewStub(
      grpc::CreateChannel(server_->address(), grpc::SslCredentials(no_cert)));
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(2));
    EXPECT_FALSE(anonymous->Predict(&context, request, &response).ok());
  }
}

// Reads the text of the server's /metrics endpoint.
std::string ScrapeMetrics(int port) {
  const auto body = dcm::testing::RunCommand(
      absl::StrCat("curl -sf http://127.0.0.1:", port, "/metrics"));
  EXPECT_EQ(body.exit_code, 0) << body.err;
  return body.out;
}

// The value of the sample line starting with `series` ("name{labels}" or
// "name"), or -1 when the text has none.
double SampleValue(const std::string& text, const std::string& series) {
  size_t at = 0;
  while ((at = text.find(series + " ", at)) != std::string::npos) {
    if (at == 0 || text[at - 1] == '\n')
      return std::stod(text.substr(at + series.size() + 1));
    at += series.size();
  }
  return -1;
}

int64_t CountOf(const dcm::v1::GetStatusResponse& status,
                const std::string& code) {
  for (const dcm::v1::Counter& c : status.requests_by_code())
    if (c.name() == code) return c.value();
  return 0;
}

TEST_F(ServerE2ETest, FullQueueAnswersResourceExhaustedAndEveryOtherCallOk) {
  ServerOptions o = Options();
  o.batcher.max_queue = 2;
  // The worker waits this long for a batch to fill, so the queue stays full
  // while the flood arrives.
  o.batcher.max_queue_delay = absl::Milliseconds(500);
  Start(o);
  const PredictRequest request = Request("alpha", Tracks(1, ObsLen()));

  constexpr int kCalls = 32;
  struct Call {
    grpc::ClientContext context;
    PredictResponse response;
    grpc::Status status;
    std::unique_ptr<grpc::ClientAsyncResponseReader<PredictResponse>> rpc;
  };
  grpc::CompletionQueue cq;
  std::vector<std::unique_ptr<Call>> calls;
  for (int i = 0; i < kCalls; ++i) {
    auto call = std::make_unique<Call>();
    call->context.set_deadline(std::chrono::system_clock::now() +
                               std::chrono::seconds(30));
    call->rpc = predict_->AsyncPredict(&call->context, request, &cq);
    call->rpc->Finish(&call->response, &call->status, call.get());
    calls.push_back(std::move(call));
  }
  for (int i = 0; i < kCalls; ++i) {
    void* tag = nullptr;
    bool ok = false;
    ASSERT_TRUE(cq.Next(&tag, &ok));
    EXPECT_TRUE(ok);
  }
  int ok = 0, exhausted = 0;
  std::map<std::string, int> others;
  for (const auto& call : calls) {
    if (call->status.ok()) {
      ++ok;
      EXPECT_EQ(call->response.agents_size(), 1);
      EXPECT_EQ(call->response.weights_version(), 1);
    } else if (call->status.error_code() ==
               grpc::StatusCode::RESOURCE_EXHAUSTED) {
      ++exhausted;
      EXPECT_TRUE(absl::StrContains(call->status.error_message(), "queue full"))
          << call->status.error_message();
    } else {
      ++others[absl::StrCat(call->status.error_code(), ": ",
                            call->status.error_message())];
    }
  }
  EXPECT_TRUE(others.empty()) << others.begin()->first;
  EXPECT_GE(ok, 1);
  EXPECT_GE(exhausted, 1);
  EXPECT_EQ(ok + exhausted, kCalls);

  // The server lives on, and counted what it answered.
  PredictResponse response;
  const grpc::Status after = Predict(request, &response);
  EXPECT_TRUE(after.ok()) << after.error_message();
  dcm::v1::GetStatusResponse status;
  auto context = Context();
  ASSERT_TRUE(
      predict_->GetStatus(context.get(), dcm::v1::GetStatusRequest(), &status)
          .ok());
  EXPECT_EQ(CountOf(status, "RESOURCE_EXHAUSTED"), exhausted);
  const std::string metrics = ScrapeMetrics(server_->metrics_port());
  EXPECT_EQ(SampleValue(metrics, "dcm_requests_total{code=\"RESOURCE_EXHAUSTED\","
                                 "method=\"Predict\"}"),
            exhausted)
      << metrics;
  EXPECT_EQ(SampleValue(metrics,
                        "dcm_requests_total{code=\"OK\",method=\"Predict\"}"),
            ok + 1)
      << metrics;
}

TEST_F(ServerE2ETest, ExpiredDeadlineIsAnsweredDeadlineExceededWithoutCompute) {
  ServerOptions o = Options();
  // Longer than the request's deadline: the window expires in the queue.
  o.batcher.max_queue_delay = absl::Milliseconds(800);
  Start(o);
  const PredictRequest request = Request("alpha", Tracks(2, ObsLen()));
  {
    PredictResponse response;
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::milliseconds(150));
    const grpc::Status s = predict_->Predict(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED)
        << s.error_message();
  }
  // The server answers the expired window when its worker wakes up (the
  // client has given up by then): wait for its counters to say so.
  dcm::v1::GetStatusResponse status;
  const absl::Time until = absl::Now() + absl::Seconds(20);
  while (absl::Now() < until) {
    status.Clear();
    auto context = Context();
    ASSERT_TRUE(
        predict_->GetStatus(context.get(), dcm::v1::GetStatusRequest(), &status)
            .ok());
    if (CountOf(status, "DEADLINE_EXCEEDED") > 0) break;
    absl::SleepFor(absl::Milliseconds(20));
  }
  EXPECT_EQ(CountOf(status, "DEADLINE_EXCEEDED"), 1);
  const std::string metrics = ScrapeMetrics(server_->metrics_port());
  EXPECT_EQ(SampleValue(metrics,
                        "dcm_requests_total{code=\"OK\",method=\"Predict\"}"),
            -1)
      << metrics;
  EXPECT_EQ(SampleValue(metrics, "dcm_dropped_expired_total"), 1) << metrics;
  // Dropped before compute: no batch was computed at all.
  EXPECT_EQ(SampleValue(metrics, "dcm_batch_agents_count"), 0) << metrics;
  EXPECT_EQ(SampleValue(metrics, "dcm_requests_total{code=\"DEADLINE_EXCEEDED\","
                                 "method=\"Predict\"}"),
            1)
      << metrics;

  // A request with time to spare waits out the queue delay and is answered.
  PredictResponse response;
  const grpc::Status s = Predict(request, &response);
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(SampleValue(ScrapeMetrics(server_->metrics_port()),
                        "dcm_batch_agents_count"),
            1);
}

// Replicas started with --shard i/n split the store's scenes by
// common/shard.h; --scenes serves a list.
TEST_F(ServerE2ETest, ShardedServersEachServeExactlyTheirScenes) {
  // SetUp published weights v1 with maps alpha and beta v1.
  constexpr int64_t kWeights = 1;
  std::vector<std::string> scenes = {"alpha", "beta"};
  for (const char* name :
       {"gamma", "delta", "epsilon", "zeta", "eta", "theta"}) {
    PublishSceneCopy(ModelDir(1), store_, name, 1, kWeights);
    scenes.push_back(name);
  }
  int in_shard0 = 0;
  for (const std::string& scene : scenes) in_shard0 += InShard(scene, 0, 2);
  // Both shards get scenes (a property of these names under the fixed hash).
  ASSERT_GT(in_shard0, 0);
  ASSERT_LT(in_shard0, static_cast<int>(scenes.size()));

  struct Replica {
    std::string name;
    std::vector<std::string> flags;
    std::set<std::string> expected;
  };
  std::vector<Replica> replicas = {
      {"shard0", {"--shard", "0/2"}, {}},
      {"shard1", {"--shard", "1/2"}, {}},
      {"list", {"--scenes", "alpha,gamma"}, {"alpha", "gamma"}}};
  for (const std::string& scene : scenes)
    replicas[InShard(scene, 0, 2) ? 0 : 1].expected.insert(scene);
  std::vector<std::unique_ptr<ServerProcess>> processes;
  for (const Replica& r : replicas) {  // all start at once
    auto p = ServerProcess::Spawn({.binary = ServerBinary(),
                                   .store = store_,
                                   .log_prefix = tmp_.path() + "/" + r.name,
                                   .flags = r.flags});
    ASSERT_TRUE(p.ok()) << p.status();
    processes.push_back(*std::move(p));
  }

  std::map<std::string, int> served_by_shards;
  for (size_t i = 0; i < replicas.size(); ++i) {
    ASSERT_TRUE(processes[i]->WaitUntilServing(absl::Seconds(60)).ok())
        << processes[i]->Log();
    const int port = processes[i]->port();
    auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", port),
                                       grpc::InsecureChannelCredentials());
    auto predict = dcm::v1::PredictionService::NewStub(channel);
    auto health = grpc::health::v1::Health::NewStub(channel);
    dcm::v1::GetStatusResponse status;
    {
      auto context = Context();
      ASSERT_TRUE(predict
                      ->GetStatus(context.get(), dcm::v1::GetStatusRequest(),
                                  &status)
                      .ok());
    }
    std::set<std::string> listed;
    for (const auto& scene : status.scenes()) listed.insert(scene.scene());
    EXPECT_EQ(listed, replicas[i].expected) << replicas[i].name;
    for (const std::string& scene : scenes) {
      const bool expected = replicas[i].expected.count(scene) > 0;
      PredictResponse response;
      auto context = Context();
      const grpc::Status s = predict->Predict(
          context.get(), Request(scene, Tracks(1, status.obs_len())),
          &response);
      HealthCheckRequest check;
      check.set_service("scene/" + scene);
      HealthCheckResponse health_response;
      auto health_context = Context();
      const grpc::Status h =
          health->Check(health_context.get(), check, &health_response);
      if (expected) {
        EXPECT_TRUE(s.ok()) << replicas[i].name << " " << scene << ": "
                            << s.error_message();
        EXPECT_EQ(response.map_version(), 1) << scene;
        EXPECT_TRUE(h.ok()) << scene;
        EXPECT_EQ(health_response.status(), HealthCheckResponse::SERVING);
      } else {
        EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND)
            << replicas[i].name << " " << scene << ": " << s.error_message();
        EXPECT_EQ(h.error_code(), grpc::StatusCode::NOT_FOUND) << scene;
      }
      if (i < 2 && s.ok()) ++served_by_shards[scene];
    }
  }
  // The two shards together serve every scene exactly once.
  for (const std::string& scene : scenes)
    EXPECT_EQ(served_by_shards[scene], 1) << scene;
  for (auto& p : processes) {
    ASSERT_EQ(::kill(p->pid(), SIGTERM), 0);
    const std::optional<int> status = p->WaitForExit(absl::Seconds(30));
    ASSERT_TRUE(status.has_value()) << p->Log();
    EXPECT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 0) << p->Log();
  }
}

// The real binary: SIGTERM flips health to NOT_SERVING (seen by Watch and
// by Check) while the port is still open, ends the open Watch stream, and
// exits 0 as soon as nothing is in flight: well before --shutdown-timeout,
// although a client keeps its Watch stream open all the time.
TEST_F(ServerE2ETest, SigtermFlipsHealthToNotServingAndExitsWithoutWaitingForWatches) {
  auto started = ServerProcess::Start(
      {.binary = ServerBinary(),
       .store = store_,
       .log_prefix = tmp_.path() + "/server",
       .drain_grace_s = 1.5,
       .flags = {"--shutdown-timeout", "30", "--log-level", "debug"}});
  ASSERT_TRUE(started.ok()) << started.status();
  ServerProcess& process = **started;
  const int port = process.port();
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", port),
                                     grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);
  HealthCheckRequest request;
  HealthCheckResponse response;
  {
    auto context = Context(5);
    ASSERT_TRUE(health->Check(context.get(), request, &response).ok());
    EXPECT_EQ(response.status(), HealthCheckResponse::SERVING);
  }
  // Watch in the background until the server ends the stream; it records
  // every status it sees and how the stream ended.
  std::vector<int> watched;
  grpc::Status watch_end;
  std::mutex mu;
  grpc::ClientContext watch_context;
  watch_context.set_deadline(std::chrono::system_clock::now() +
                             std::chrono::seconds(60));
  std::thread watcher([&] {
    auto reader = health->Watch(&watch_context, request);
    HealthCheckResponse update;
    while (reader->Read(&update)) {
      std::lock_guard<std::mutex> lock(mu);
      watched.push_back(update.status());
    }
    const grpc::Status end = reader->Finish();
    std::lock_guard<std::mutex> lock(mu);
    watch_end = end;
  });
  // Wait for the first Watch answer (SERVING), then SIGTERM.
  while (true) {
    {
      std::lock_guard<std::mutex> lock(mu);
      if (!watched.empty()) break;
    }
    absl::SleepFor(absl::Milliseconds(5));
  }
  const absl::Time sigterm = absl::Now();
  ASSERT_EQ(::kill(process.pid(), SIGTERM), 0);
  bool saw_not_serving_by_check = false;
  const absl::Time check_until = absl::Now() + absl::Seconds(1.2);
  while (absl::Now() < check_until) {
    auto context = Context(1);
    const grpc::Status s = health->Check(context.get(), request, &response);
    if (s.ok() && response.status() == HealthCheckResponse::NOT_SERVING) {
      saw_not_serving_by_check = true;
      break;
    }
    absl::SleepFor(absl::Milliseconds(10));
  }
  EXPECT_TRUE(saw_not_serving_by_check);
  // A behaviour check with a wide margin, not a speed test: with the old
  // built-in health service the open Watch held the exit for the whole
  // --shutdown-timeout (30 s).
  const std::optional<int> status = process.WaitForExit(absl::Seconds(10));
  watcher.join();
  ASSERT_TRUE(status.has_value())
      << "still running 10 s after SIGTERM (--shutdown-timeout 30)\n"
      << process.Log();
  const absl::Duration exit_after = absl::Now() - sigterm;
  EXPECT_LT(exit_after, absl::Seconds(10));
  std::printf("SIGTERM to exit: %.2f s (drain grace 1.5 s)\n",
              absl::ToDoubleSeconds(exit_after));
  EXPECT_TRUE(WIFEXITED(*status));
  EXPECT_EQ(WEXITSTATUS(*status), 0);
  {
    std::lock_guard<std::mutex> lock(mu);
    ASSERT_EQ(watched.size(), 2u);
    EXPECT_EQ(watched.front(), HealthCheckResponse::SERVING);
    EXPECT_EQ(watched.back(), HealthCheckResponse::NOT_SERVING);
    // Ended by the server's health service, not by a forced cancel.
    EXPECT_EQ(watch_end.error_code(), grpc::StatusCode::UNAVAILABLE)
        << watch_end.error_message();
    EXPECT_EQ(watch_end.error_message(), "server is shutting down");
  }
  const std::string log = process.Log();
  EXPECT_TRUE(absl::StrContains(log, absl::StrCat("listening on 127.0.0.1:", port)))
      << log;
  EXPECT_TRUE(absl::StrContains(log, "draining")) << log;
}

// --help names every flag, and the defaults bind to loopback only.
TEST_F(ServerE2ETest, HelpDocumentsEveryFlagAndDefaultsBindLoopback) {
  const auto help = dcm::testing::RunCommand(ServerBinary() + " --help");
  ASSERT_EQ(help.exit_code, 0) << help.err;
  for (const char* flag :
       {"--store", "--address", "--port-file", "--metrics-port-file",
        "--metrics-address",
        "--keep-versions", "--poll-interval", "--no-inotify", "--threads",
        "--batch-threads", "--max-batch-agents", "--max-queue-delay-us",
        "--max-queue", "--no-batching", "--max-agents", "--max-samples",
        "--max-upload-bytes", "--fallback", "--admin-token",
        "--admin-token-file", "--tls-cert", "--tls-key", "--tls-client-ca",
        "--scenes", "--shard", "--drain-grace", "--shutdown-timeout",
        "--log-level"}) {
    EXPECT_TRUE(absl::StrContains(help.out, std::string(flag) + " "))
        << flag << "\n" << help.out;
  }
  EXPECT_TRUE(absl::StrContains(help.out, "--address TEXT=127.0.0.1:50051"))
      << help.out;
  EXPECT_TRUE(
      absl::StrContains(help.out, "--metrics-address TEXT=127.0.0.1:9464"))
      << help.out;
  EXPECT_FALSE(absl::StrContains(help.out, "0.0.0.0:")) << help.out;
  // A bad flag value is one line naming it and exit code 2.
  const auto bad = dcm::testing::RunCommand(
      ServerBinary() + " --store /nonexistent-store --shard 2/2");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_TRUE(absl::StrContains(bad.err, "--shard")) << bad.err;
}

}  // namespace
}  // namespace dcm::server
