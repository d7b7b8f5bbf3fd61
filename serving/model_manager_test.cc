// ModelManager over real store directories: selection, swaps, retention,
// refused versions, pin / rollback, Acquire, uploads, the inotify watcher.
#include "serving/model_manager.h"

#include <sys/stat.h>
#include <torch/torch.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "absl/strings/match.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "gtest/gtest.h"
#include "serving/engine.h"
#include "serving/test_util.h"
#include "store/store.h"
#include "trainer/publish.h"

namespace dcm::serving {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

// testing::TorchThreadsEnvironment is registered once for the executable, in
// engine_test.cc.

class ModelManagerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = tmp_.path() + "/store";
    ASSERT_TRUE(fs::create_directories(root_));
  }

  // Saves model number `n` (seeded by n) and returns its directory.
  std::string Model(int n) {
    const std::string dir = tmp_.path() + "/model" + std::to_string(n);
    testing::SaveTinyModel(dir, 100 + n);
    return dir;
  }

  std::unique_ptr<ModelManager> Manager(int keep = 3, bool inotify = false) {
    auto m = ModelManager::Create({.store_root = root_,
                                   .keep_versions = keep,
                                   .use_inotify = inotify,
                                   .poll_interval = absl::ZeroDuration()});
    EXPECT_TRUE(m.ok()) << m.status();
    EXPECT_TRUE((*m)->Start().ok());
    return *std::move(m);
  }

  static std::pair<int64_t, int64_t> Serving(const ModelManager& m,
                                             const std::string& scene) {
    auto s = m.Acquire(scene);
    if (!s.ok()) return {-1, -1};
    return {(*s)->weights_version, (*s)->map_version};
  }

  static const SceneState* Scene(const ManagerStatus& st,
                                 const std::string& name) {
    for (const auto& s : st.scenes)
      if (s.scene == name) return &s;
    return nullptr;
  }

  static const VersionState* MapVersion(const ManagerStatus& st,
                                        const std::string& scene, int64_t v) {
    const SceneState* s = Scene(st, scene);
    if (s == nullptr) return nullptr;
    for (const auto& m : s->map_versions)
      if (m.version == v) return &m;
    return nullptr;
  }

  // Publishes model `dir` fully (weights + both maps) through the trainer.
  void PublishAll(const std::string& dir) {
    ASSERT_TRUE(trainer::PublishModel(dir, root_, {}).ok());
  }

  std::string MapFile(const std::string& scene, int64_t v) {
    return root_ + "/maps/" + scene + "/" + std::to_string(v) + "/map.pt";
  }

  TempDir tmp_;
  std::string root_;
};

TEST_F(ModelManagerTest, EmptyStoreServesNothingAndUnknownSceneIsNotFound) {
  auto m = Manager();
  EXPECT_EQ(m->Acquire("alpha").status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(m->GetStatus().scenes.empty());
  EXPECT_EQ(ModelManager::Create({.store_root = root_ + "/missing"}).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(ModelManager::Create({.store_root = root_, .keep_versions = 0})
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(ModelManagerTest, InitialScanServesTheTrainersPublication) {
  PublishAll(Model(1));
  auto m = Manager();
  auto alpha = m->Acquire("alpha");
  ASSERT_TRUE(alpha.ok()) << alpha.status();
  EXPECT_EQ((*alpha)->weights_version, 1);
  EXPECT_EQ((*alpha)->map_version, 1);
  EXPECT_EQ((*alpha)->scene.height, 64);
  EXPECT_EQ((*alpha)->scene.width, 80);
  EXPECT_DOUBLE_EQ((*alpha)->scene.scale, 12.0);
  ASSERT_TRUE((*alpha)->scene.world_from_pixel.has_value());
  EXPECT_DOUBLE_EQ((*(*alpha)->scene.world_from_pixel)[0], 0.05);
  EXPECT_EQ((*alpha)->obs_len, testing::TinyConfig().obs_len);
  auto beta = m->Acquire("beta");
  ASSERT_TRUE(beta.ok());
  EXPECT_FALSE((*beta)->scene.world_from_pixel.has_value());
  const ManagerStatus st = m->GetStatus();
  ASSERT_EQ(st.scenes.size(), 2u);
  EXPECT_EQ(st.scenes[0].state, SceneLoadState::kServing);
  EXPECT_EQ(st.reloads_ok, 3);
  EXPECT_EQ(st.reloads_failed, 0);
  // Weights (generator + aux) and two maps: at least the maps' floats.
  EXPECT_GT(st.loaded_bytes, 4 * 2 * (64 * 80 + 64 * 64));
}

TEST_F(ModelManagerTest, ScenesMoveToV2WhenTheirV2MapHasLoaded) {
  PublishAll(Model(1));
  auto m = Manager();
  const std::string v2 = Model(2);
  ASSERT_EQ(testing::PublishWeightsOnly(v2, root_), 2);
  m->Reload();
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
  ASSERT_EQ(testing::PublishMap(v2, root_, 0, 2), 2);
  m->Reload();
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{2}, int64_t{2}));
  EXPECT_EQ(Serving(*m, "beta"), std::make_pair(int64_t{1}, int64_t{1}));
  ASSERT_EQ(testing::PublishMap(v2, root_, 1, 2), 2);
  const ReloadReport report = m->Reload();
  ASSERT_EQ(report.events.size(), 1u);
  EXPECT_EQ(report.events[0].series, "maps/beta");
  EXPECT_TRUE(report.events[0].ok);
  EXPECT_EQ(Serving(*m, "beta"), std::make_pair(int64_t{2}, int64_t{2}));
  EXPECT_TRUE(m->Reload().events.empty());  // nothing new
}

TEST_F(ModelManagerTest, HeldServableStaysValidAfterASwapAndIsFreedOnRelease) {
  PublishAll(Model(1));
  auto m = Manager(/*keep=*/1);
  auto held = m->Acquire("alpha");
  ASSERT_TRUE(held.ok());
  std::weak_ptr<const LoadedMap> old_map = (*held)->map;
  std::weak_ptr<const LoadedWeights> old_weights = (*held)->weights;
  const int o = (*held)->obs_len;
  WindowInput in{*held, testing::Tracks(2, o, 20, 20), 2, 7};
  const WindowInput* ptr = &in;
  auto before = PredictWindows(absl::MakeConstSpan(&ptr, 1));
  ASSERT_TRUE(before.ok());

  PublishAll(Model(2));
  m->Reload();
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{2}, int64_t{2}));
  EXPECT_EQ((*held)->map_version, 1);
  auto after = PredictWindows(absl::MakeConstSpan(&ptr, 1));
  ASSERT_TRUE(after.ok());
  EXPECT_EQ((*before)[0][1][1].back().x, (*after)[0][1][1].back().x);
  EXPECT_FALSE(old_map.expired());
  in.servable.reset();
  held = absl::UnavailableError("released");
  EXPECT_TRUE(old_map.expired());
  EXPECT_TRUE(old_weights.expired());
}

TEST_F(ModelManagerTest, BrokenMapVersionsAreNeverServed) {
  const std::string v1 = Model(1);
  PublishAll(v1);
  auto m = Manager();
  auto store = *store::CheckpointStore::Create({.root = root_});
  struct Case {
    std::string name, reason;
    std::function<void()> make;
  };
  int64_t next = 2;
  const std::vector<Case> cases = {
      {"truncated", "checksum",
       [&] {
         testing::PublishMap(v1, root_, 0, 1);
         fs::resize_file(MapFile("alpha", next), 100);
       }},
      {"flipped byte", "checksum",
       [&] {
         testing::PublishMap(v1, root_, 0, 1);
         std::fstream f(MapFile("alpha", next),
                        std::ios::in | std::ios::out | std::ios::binary);
         f.seekg(200);
         char c;
         f.get(c);
         f.seekp(200);
         f.put(static_cast<char>(c ^ 0x5a));
       }},
      {"wrong shape", "shape",
       [&] {
         const std::string file = tmp_.path() + "/wrong.pt";
         testing::WriteMapFile(file, 2, 64, 81);
         testing::PublishMap(v1, root_, 0, 1, nullptr, file);
       }},
      {"missing manifest", "manifest",
       [&] {
         testing::PublishMap(v1, root_, 0, 1);
         fs::remove(root_ + "/maps/alpha/" + std::to_string(next) +
                    "/manifest.json");
       }},
      {"unknown weights", "incompatible",
       [&] { testing::PublishMap(v1, root_, 0, 9); }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    c.make();
    const ReloadReport report = m->Reload();
    ASSERT_EQ(report.events.size(), 1u);
    EXPECT_FALSE(report.events[0].ok);
    EXPECT_EQ(report.events[0].reason, c.reason) << report.events[0].error;
    EXPECT_EQ(report.events[0].version, next);
    EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
    const ManagerStatus st = m->GetStatus();
    const VersionState* vs = MapVersion(st, "alpha", next);
    ASSERT_NE(vs, nullptr);
    EXPECT_FALSE(vs->loaded);
    EXPECT_FALSE(vs->error.empty());
    EXPECT_TRUE(absl::StrContains(st.last_reload_error, "maps/alpha v" +
                                                             std::to_string(next)));
    if (c.reason != "incompatible") {
      EXPECT_TRUE(m->Reload().events.empty());  // not retried
    }
    ++next;
  }
  // A staging directory left by a killed writer: ignored.
  {
    auto writer = store->BeginVersion(store::Kind::kMap, "alpha");
    ASSERT_TRUE(writer.ok());
    fs::copy_file(v1 + "/maps/0/map.pt", (*writer)->dir() + "/map.pt");
    std::ofstream((*writer)->dir() + "/manifest.json") << "{}";
    const ReloadReport report = m->Reload();
    for (const auto& e : report.events) EXPECT_EQ(e.reason, "incompatible");
    EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
  }
  // Restoring the manifest of the version that lost it: retried and served.
  const int64_t fixed = 5;
  {
    auto good = testing::PublishMap(v1, root_, 0, 1);
    const std::string from = root_ + "/maps/alpha/" + std::to_string(good);
    fs::remove(MapFile("alpha", fixed));
    fs::copy_file(from + "/map.pt", MapFile("alpha", fixed));
    std::string manifest = *ReadFileToString(from + "/manifest.json");
    const std::string a = "\"version\": " + std::to_string(good);
    manifest.replace(manifest.find(a), a.size(),
                     "\"version\": " + std::to_string(fixed));
    std::ofstream(root_ + "/maps/alpha/5/manifest.json") << manifest;
  }
  m->Reload();
  const ManagerStatus st = m->GetStatus();
  EXPECT_TRUE(MapVersion(st, "alpha", fixed)->loaded);
  EXPECT_EQ(Serving(*m, "alpha").second, next);  // the newest good one
}

TEST_F(ModelManagerTest, ScansRemoveStaleStagingButNotALiveWriters) {
  PublishAll(Model(1));
  auto store = store::CheckpointStore::Create({.root = root_});
  ASSERT_TRUE(store.ok());
  // A killed publisher's leftovers: nobody holds their lock.
  const std::string dead = root_ + "/.staging/map-alpha-999999-00000000deadbeef";
  ASSERT_TRUE(fs::create_directories(dead));
  std::ofstream(dead + "/map.pt") << "half a map";
  auto live = (*store)->BeginVersion(store::Kind::kMap, "alpha");
  ASSERT_TRUE(live.ok());
  std::ofstream((*live)->dir() + "/map.pt") << "being written";

  // The default margin keeps anything fresh, dead or alive.
  {
    auto m = Manager();
    EXPECT_TRUE(fs::exists(dead));
  }
  auto m = ModelManager::Create({.store_root = root_,
                                 .use_inotify = false,
                                 .poll_interval = absl::ZeroDuration(),
                                 .clean_staging_after = absl::ZeroDuration()});
  ASSERT_TRUE(m.ok());
  ASSERT_TRUE((*m)->Start().ok());
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists((*live)->dir() + "/map.pt"));
  EXPECT_EQ(Serving(**m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
  // The live writer still publishes.
  auto v = (*live)->Commit({});
  EXPECT_TRUE(v.ok()) << v.status();
}

TEST_F(ModelManagerTest, CorruptWeightsAreNeverServed) {
  PublishAll(Model(1));
  auto m = Manager();
  PublishAll(Model(2));
  // Flip a byte of the new generator.
  const std::string gen = root_ + "/weights/2/generator.pt";
  std::fstream f(gen, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(300);
  char c;
  f.get(c);
  f.seekp(300);
  f.put(static_cast<char>(c ^ 0x5a));
  f.close();
  const ReloadReport report = m->Reload();
  ASSERT_EQ(report.events.size(), 3u);  // weights v2, then both v2 maps
  EXPECT_EQ(report.events[0].series, "weights");
  EXPECT_EQ(report.events[0].reason, "checksum");
  EXPECT_EQ(report.events[1].reason, "incompatible");
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
  EXPECT_EQ(Serving(*m, "beta"), std::make_pair(int64_t{1}, int64_t{1}));
  const ManagerStatus st = m->GetStatus();
  ASSERT_EQ(st.weights_versions.size(), 2u);
  EXPECT_FALSE(st.weights_versions[1].loaded);
  EXPECT_TRUE(absl::StrContains(st.weights_versions[1].error, "generator.pt"));
  EXPECT_EQ(st.reloads_failed, 3);
}

TEST_F(ModelManagerTest, KeepsTheNewestVersionsLoaded) {
  for (int n = 1; n <= 3; ++n) PublishAll(Model(n));
  auto m = Manager(/*keep=*/2);
  const ManagerStatus st = m->GetStatus();
  ASSERT_EQ(st.weights_versions.size(), 2u);  // v1 never loaded
  EXPECT_EQ(st.weights_versions[0].version, 2);
  EXPECT_TRUE(st.weights_versions[1].serving);
  PublishAll(Model(4));
  m->Reload();
  const ManagerStatus st2 = m->GetStatus();
  std::vector<int64_t> loaded;
  for (const auto& w : st2.weights_versions)
    if (w.loaded) loaded.push_back(w.version);
  EXPECT_EQ(loaded, (std::vector<int64_t>{3, 4}));
  EXPECT_FALSE(MapVersion(st2, "alpha", 2)->loaded);
  EXPECT_TRUE(MapVersion(st2, "alpha", 3)->loaded);
  EXPECT_EQ(m->Acquire("alpha", 2).status().code(), absl::StatusCode::kNotFound);
  EXPECT_LT(st2.loaded_bytes, 3 * st.loaded_bytes / 2 + 1);
}

TEST_F(ModelManagerTest, PinUnpinAndRollback) {
  PublishAll(Model(1));
  PublishAll(Model(2));
  auto m = Manager();
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{2}, int64_t{2}));
  auto rolled = m->Rollback("alpha");
  ASSERT_TRUE(rolled.ok()) << rolled.status();
  ASSERT_EQ(rolled->size(), 1u);
  EXPECT_EQ((*rolled)[0].pinned_map_version, 1);
  EXPECT_EQ((*rolled)[0].serving_map_version, 1);
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
  EXPECT_EQ(Serving(*m, "beta"), std::make_pair(int64_t{2}, int64_t{2}));
  EXPECT_EQ(m->Rollback("alpha").status().code(),
            absl::StatusCode::kFailedPrecondition);
  PublishAll(Model(3));
  m->Reload();
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
  EXPECT_EQ(Serving(*m, "beta"), std::make_pair(int64_t{3}, int64_t{3}));
  auto unpinned = m->Pin("alpha", 0);
  ASSERT_TRUE(unpinned.ok());
  EXPECT_EQ(unpinned->serving_map_version, 3);
  EXPECT_EQ(m->Pin("alpha", 42).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(m->Pin("nope", 1).status().code(), absl::StatusCode::kNotFound);
  auto pinned = m->Pin("alpha", 2);
  ASSERT_TRUE(pinned.ok());
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{2}, int64_t{2}));
  auto all = m->Rollback("");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 2u);
  EXPECT_EQ(Serving(*m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
  EXPECT_EQ(Serving(*m, "beta"), std::make_pair(int64_t{2}, int64_t{2}));
}

TEST_F(ModelManagerTest, AcquiresPinnedVersions) {
  PublishAll(Model(1));
  PublishAll(Model(2));
  auto m = Manager();
  auto one = m->Acquire("alpha", 1);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ((*one)->weights_version, 1);
  auto by_weights = m->Acquire("beta", 0, 1);
  ASSERT_TRUE(by_weights.ok());
  EXPECT_EQ((*by_weights)->map_version, 1);
  auto missing = m->Acquire("alpha", 7);
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(absl::StrContains(missing.status().message(), "loaded: 1, 2"))
      << missing.status();
  EXPECT_EQ(m->Acquire("alpha", 1, 2).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(m->Acquire("alpha", 0, 5).status().code(), absl::StatusCode::kNotFound);
}

std::string Png(int rows, int cols, int channels = 3) {
  cv::Mat img(rows, cols, channels == 3 ? CV_8UC3 : CV_8UC1);
  cv::randu(img, 0, 255);
  std::vector<uint8_t> bytes;
  cv::imencode(".png", img, bytes);
  return std::string(bytes.begin(), bytes.end());
}

TEST_F(ModelManagerTest, UploadedSceneIsPredictableAtOnce) {
  PublishAll(Model(1));
  auto m = Manager();
  SceneUpload up{.scene = "gamma",
                 .world_from_pixel = std::array<double, 9>{0.04, 0, 0, 0, 0.04, 0, 0, 0, 1},
                 .image_bytes = Png(48, 72),
                 .label_format = SceneUpload::LabelFormat::kPng,
                 .label_bytes = Png(48, 72, 1)};
  auto result = m->UploadScene(up);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->map_version, 1);
  EXPECT_EQ(result->weights_version, 1);
  EXPECT_EQ(result->height, 48);
  EXPECT_EQ(result->width, 72);
  auto s = m->Acquire("gamma");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ((*s)->map->height(), 48);
  EXPECT_EQ((*s)->map->width(), 72);
  // 25 px/m x (alpha: 12 px per unit / 20 px/m = 0.6 m per unit) = 15.
  EXPECT_NEAR((*s)->scene.scale, 15.0, 1e-9);
  WindowInput in{*s, testing::Tracks(2, (*s)->obs_len, 10, 10), 2, 3};
  const WindowInput* ptr = &in;
  EXPECT_TRUE(PredictWindows(absl::MakeConstSpan(&ptr, 1)).ok());
  auto store = *store::CheckpointStore::Create({.root = root_});
  auto files = store->OpenVersion(store::Kind::kMap, "gamma", 1);
  ASSERT_TRUE(files.ok());
  EXPECT_EQ(files->files.count("image.png"), 1u);
  EXPECT_EQ(files->files.count("labels.png"), 1u);
  EXPECT_EQ(files->manifest.metadata["source"], "upload");
}

TEST_F(ModelManagerTest, BadUploadsLeaveTheStoreUnchanged) {
  PublishAll(Model(1));
  auto m = Manager();
  const SceneUpload good{.scene = "gamma", .scale = 10, .image_bytes = Png(40, 40)};
  struct Case {
    std::string field;
    SceneUpload upload;
  };
  std::vector<Case> cases;
  auto add = [&](std::string field, auto edit) {
    SceneUpload u = good;
    edit(u);
    cases.push_back({field, u});
  };
  add("scene", [](SceneUpload& u) { u.scene = "../x"; });
  add("image", [](SceneUpload& u) { u.image_bytes = "not an image"; });
  add("image", [](SceneUpload& u) { u.image_bytes.clear(); });
  add("image", [](SceneUpload& u) { u.image_bytes = Png(32, 4097); });
  add("world_from_pixel", [](SceneUpload& u) {
    u.world_from_pixel = std::array<double, 9>{1, 2, 3, 2, 4, 6, 0, 0, 1};
  });
  add("world_from_pixel", [](SceneUpload& u) {
    u.world_from_pixel = std::array<double, 9>{1, 0, 0, 0, std::nan(""), 0, 0, 0, 1};
  });
  add("scale", [](SceneUpload& u) { u.scale = -1; });
  add("scale", [](SceneUpload& u) { u.scale = 0; });
  // fuzz/upload_stream_fuzzer: published, then failed its warm-up.
  add("scale", [](SceneUpload& u) { u.scale = 5.8325042736093159e+164; });
  add("scale", [](SceneUpload& u) { u.scale = 1e-9; });
  add("world_from_pixel", [](SceneUpload& u) {  // 10 um per pixel: 6e4 px per unit
    u.scale = 0;
    u.world_from_pixel = std::array<double, 9>{1e-5, 0, 0, 0, 1e-5, 0, 0, 0, 1};
  });
  add("labels", [](SceneUpload& u) {
    u.label_format = SceneUpload::LabelFormat::kPng;
    u.label_bytes = Png(40, 41, 1);
  });
  add("labels", [](SceneUpload& u) {
    u.label_format = SceneUpload::LabelFormat::kPolygonsJson;
    u.label_bytes = R"({"image_size": [40, 40], "walkable": {"positive": [[[0, 0]]]}})";
  });
  add("labels", [](SceneUpload& u) {
    u.label_format = SceneUpload::LabelFormat::kPolygonsJson;
    u.label_bytes = R"({"image_size": [30, 40]})";
  });
  auto store = *store::CheckpointStore::Create({.root = root_});
  for (const Case& c : cases) {
    auto r = m->UploadScene(c.upload);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << c.field;
    EXPECT_TRUE(absl::StartsWith(r.status().message(), c.field)) << r.status();
    EXPECT_TRUE(store->ListVersions(store::Kind::kMap, "gamma")->empty());
  }
  EXPECT_FALSE(fs::exists(root_ + "/.staging") &&
               !fs::is_empty(root_ + "/.staging"));
  // The good one with polygon labels works.
  SceneUpload ok = good;
  ok.label_format = SceneUpload::LabelFormat::kPolygonsJson;
  ok.label_bytes =
      R"({"image_size": [40, 40], "walkable": {"positive": [[[0, 0], [10, 0], [10, 10]]]}})";
  auto r = m->UploadScene(ok);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(*store->ListVersions(store::Kind::kMap, "gamma"),
            std::vector<int64_t>{1});
}

TEST_F(ModelManagerTest, UploadNeedsWeightsWithMaps) {
  auto m = Manager();
  auto r = m->UploadScene({.scene = "gamma", .scale = 10, .image_bytes = Png(40, 40)});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST_F(ModelManagerTest, MapFreeWeightsServeTheirScenes) {
  predictor::ModelConfig c = testing::TinyConfig();
  c.use_maps = false;
  c.use_labels = false;
  const std::string dir = tmp_.path() + "/sgan";
  testing::SaveTinyModel(dir, 5, c);
  ASSERT_TRUE(trainer::PublishModel(dir, root_, {}).ok());
  auto m = Manager();
  auto s = m->Acquire("alpha");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ((*s)->map, nullptr);
  EXPECT_EQ((*s)->map_version, 0);
  WindowInput in{*s, testing::Tracks(2, (*s)->obs_len, 10, 10), 2, 3};
  const WindowInput* ptr = &in;
  EXPECT_TRUE(PredictWindows(absl::MakeConstSpan(&ptr, 1)).ok());
}

class Listener : public ManagerListener {
 public:
  void OnReload(const ReloadEvent& e) override {
    absl::MutexLock l(&mu);
    events.push_back(e);
  }
  void OnSceneState(const std::string& scene, bool serving) override {
    absl::MutexLock l(&mu);
    states.emplace_back(scene, serving);
  }
  absl::Mutex mu;
  std::vector<ReloadEvent> events;
  std::vector<std::pair<std::string, bool>> states;
};

TEST_F(ModelManagerTest, InotifyPicksUpANewVersionWithoutReload) {
  auto m = ModelManager::Create({.store_root = root_,
                                 .use_inotify = true,
                                 .poll_interval = absl::ZeroDuration()});
  ASSERT_TRUE(m.ok());
  Listener listener;
  (*m)->SetListener(&listener);
  ASSERT_TRUE((*m)->Start().ok());
  EXPECT_EQ((*m)->Acquire("alpha").status().code(), absl::StatusCode::kNotFound);
  // The maps directory and the scene directories appear after Start.
  PublishAll(Model(1));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < deadline &&
         !((*m)->Acquire("alpha").ok() && (*m)->Acquire("beta").ok())) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(Serving(**m, "alpha"), std::make_pair(int64_t{1}, int64_t{1}));
  EXPECT_EQ(Serving(**m, "beta"), std::make_pair(int64_t{1}, int64_t{1}));
  const std::string v2 = Model(2);
  const auto published = std::chrono::steady_clock::now();
  PublishAll(v2);
  const auto deadline2 = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < deadline2 &&
         !(Serving(**m, "alpha").second == 2 && Serving(**m, "beta").second == 2)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  // Reported, not asserted (no timed assertions in unit tests).
  RecordProperty("publish_to_serve_ms",
                 static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                      std::chrono::steady_clock::now() - published)
                                      .count()));
  EXPECT_EQ(Serving(**m, "alpha"), std::make_pair(int64_t{2}, int64_t{2}));
  EXPECT_EQ(Serving(**m, "beta"), std::make_pair(int64_t{2}, int64_t{2}));
  (*m)->Stop();
  absl::MutexLock l(&listener.mu);
  EXPECT_EQ(listener.events.size(), 6u);
  ASSERT_FALSE(listener.states.empty());
  EXPECT_TRUE(listener.states[0].second);
}

// Holds the first scene notice until released.
class HoldingListener : public ManagerListener {
 public:
  void OnReload(const ReloadEvent&) override {}
  void OnSceneState(const std::string&, bool) override {
    absl::MutexLock l(&mu);
    entered = true;
    mu.Await(absl::Condition(&released));
    delivered = true;
  }
  absl::Mutex mu;
  bool entered ABSL_GUARDED_BY(mu) = false;
  bool released ABSL_GUARDED_BY(mu) = false;
  bool delivered ABSL_GUARDED_BY(mu) = false;
};

// An upload's Reload can find its version already loaded by the watcher's
// scan, whose notices (the scene's health) are still on their way: the call
// must not return before them, or a client told "uploaded" reads the scene's
// health as unknown (ServerE2ETest.UploadedSceneIsPredictableAtOnce failed so
// under load).
TEST_F(ModelManagerTest, AReloadReturnsOnlyAfterAnEarlierScansNoticesAreOut) {
  auto m = ModelManager::Create({.store_root = root_,
                                 .use_inotify = false,
                                 .poll_interval = absl::ZeroDuration()});
  ASSERT_TRUE(m.ok()) << m.status();
  HoldingListener listener;
  (*m)->SetListener(&listener);
  ASSERT_TRUE((*m)->Start().ok());
  PublishAll(Model(1));
  std::thread first([&] { (*m)->Reload(); });
  {
    absl::MutexLock l(&listener.mu);
    listener.mu.Await(absl::Condition(&listener.entered));
  }
  std::atomic<bool> second_returned{false};
  bool delivered_before_second_returned = false;
  std::thread second([&] {
    (*m)->Reload();
    absl::MutexLock l(&listener.mu);
    delivered_before_second_returned = listener.delivered;
    second_returned = true;
  });
  absl::SleepFor(absl::Milliseconds(200));
  EXPECT_FALSE(second_returned.load())
      << "returned while the first scan's notice was held";
  {
    absl::MutexLock l(&listener.mu);
    listener.released = true;
  }
  first.join();
  second.join();
  EXPECT_TRUE(delivered_before_second_returned);
  EXPECT_TRUE((*m)->Acquire("alpha").ok());
}

}  // namespace
}  // namespace dcm::serving
