// ModelManager: the scan (Source = store listing + StoreWatcher, Loader =
// loader.h, Manager = the policy below). Design notes: docs/serving.md.
#include "serving/model_manager.h"

#include <spdlog/spdlog.h>
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <set>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/mutex.h"
#include "common/file.h"
#include "common/status.h"
#include "serving/engine.h"
#include "serving/loader.h"
#include "serving/scene_upload.h"
#include "serving/store_source.h"
#include "store/store.h"

namespace dcm::serving {
namespace {

using store::Kind;

// Identifies the manifest.json a failed version was tried with: a failed
// version is retried only when this changes.
struct FileKey {
  bool exists = false;
  uint64_t inode = 0;
  int64_t mtime_ns = 0;
  int64_t size = 0;
  bool operator==(const FileKey& o) const {
    return exists == o.exists && inode == o.inode && mtime_ns == o.mtime_ns &&
           size == o.size;
  }
};

FileKey StatManifest(const std::string& version_dir) {
  struct stat st;
  FileKey key;
  if (stat((version_dir + "/manifest.json").c_str(), &st) != 0) return key;
  key.exists = true;
  key.inode = st.st_ino;
  key.mtime_ns = int64_t{st.st_mtim.tv_sec} * 1000000000 + st.st_mtim.tv_nsec;
  key.size = st.st_size;
  return key;
}

struct WeightsEntry {
  std::shared_ptr<const LoadedWeights> weights;  // null: failed or unloaded
  bool failed = false;
  std::string reason, error;
  FileKey key;
  bool use_maps = true;
  std::vector<SceneInfo> scenes;  // of the manifest
};

struct MapEntry {
  int64_t weights_version = 0;
  std::shared_ptr<const Servable> servable;  // null: failed or unloaded
  bool failed = false;
  // Retry at every scan (the failure may pass: its weights were missing).
  bool retry = false;
  std::string reason, error;
  FileKey key;
};

struct SceneEntry {
  std::map<int64_t, MapEntry> maps;
  int64_t pinned = 0;
  std::shared_ptr<const Servable> serving;
};

// The "loader" logger when main() made one, else the default logger.
std::shared_ptr<spdlog::logger> Log() {
  std::shared_ptr<spdlog::logger> log = spdlog::get("loader");
  return log != nullptr ? log : spdlog::default_logger();
}

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
      .count();
}

std::string LoadedList(const SceneEntry& s) {
  std::vector<int64_t> v;
  for (const auto& [version, m] : s.maps)
    if (m.servable) v.push_back(version);
  return v.empty() ? "none" : absl::StrJoin(v, ", ");
}

}  // namespace

class ModelManager::Impl {
 public:
  Impl(ManagerOptions options, std::unique_ptr<store::CheckpointStore> store)
      : options_(std::move(options)), store_(std::move(store)) {}

  ManagerOptions options_;
  const std::unique_ptr<store::CheckpointStore> store_;
  ManagerListener* listener_ = nullptr;
  std::unique_ptr<StoreWatcher> watcher_;

  // Serialises scans, pins and the load step of uploads.
  absl::Mutex scan_mu_;
  // Keeps the listener's notices in scan order (ReleaseScanAndDeliver).
  absl::Mutex deliver_mu_ ABSL_ACQUIRED_AFTER(scan_mu_);
  // Guards the state below; held only to read or swap entries and pointers.
  mutable absl::Mutex mu_;
  std::map<int64_t, WeightsEntry> weights_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, SceneEntry> scenes_ ABSL_GUARDED_BY(mu_);
  int64_t reloads_ok_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t reloads_failed_ ABSL_GUARDED_BY(mu_) = 0;
  std::string last_reload_error_ ABSL_GUARDED_BY(mu_);

  // What a scan tells the listener once the locks are released.
  struct Notices {
    std::vector<ReloadEvent> events;
    std::vector<std::pair<std::string, bool>> scene_states;
  };

  ReloadReport Reload() ABSL_LOCKS_EXCLUDED(scan_mu_, mu_) {
    Notices notices;
    scan_mu_.Lock();
    CleanStagingLocked();
    ScanLocked(&notices);
    ReleaseScanAndDeliver(notices);
    return ReloadReport{notices.events};
  }

  // Releases scan_mu_ and tells the listener what the scan found. deliver_mu_
  // is taken before scan_mu_ is released, so a caller whose scan came after
  // another's returns only once the other's notices are out: when an upload
  // (or a pin) returns, the health of the scene it changed is already set,
  // even if the store watcher's scan loaded the version first.
  void ReleaseScanAndDeliver(const Notices& notices)
      ABSL_UNLOCK_FUNCTION(scan_mu_) ABSL_LOCKS_EXCLUDED(deliver_mu_) {
    deliver_mu_.Lock();
    scan_mu_.Unlock();
    Deliver(notices);
    deliver_mu_.Unlock();
  }

  void Deliver(const Notices& n) {
    if (listener_ == nullptr) return;
    for (const ReloadEvent& e : n.events) listener_->OnReload(e);
    for (const auto& [scene, serving] : n.scene_states)
      listener_->OnSceneState(scene, serving);
  }

  void Record(ReloadEvent event, Notices* notices) ABSL_LOCKS_EXCLUDED(mu_) {
    {
      absl::MutexLock l(&mu_);
      if (event.ok) {
        ++reloads_ok_;
      } else {
        ++reloads_failed_;
        last_reload_error_ =
            absl::StrCat(event.series, " v", event.version, ": ", event.error);
      }
    }
    if (event.ok) {
      Log()->info("loaded {} v{} in {:.3f} s", event.series,
                   event.version, event.seconds);
    } else {
      Log()->warn("refused {} v{} ({}): {}", event.series,
                   event.version, event.reason, event.error);
    }
    notices->events.push_back(std::move(event));
  }

  // Loads weights `v` (not known, or failed with a changed manifest) and
  // records the outcome. Returns whether it is now loaded.
  bool LoadWeights(int64_t v, Notices* notices)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(scan_mu_) {
    const auto start = std::chrono::steady_clock::now();
    WeightsEntry entry;
    entry.key = StatManifest(store_->VersionDir(Kind::kWeights, "", v));
    absl::StatusOr<WeightsVersion> loaded = LoadWeightsVersion(*store_, v);
    ReloadEvent event;
    event.series = "weights";
    event.version = v;
    event.ok = loaded.ok();
    if (loaded.ok()) {
      entry.weights = loaded->weights;
      entry.use_maps = loaded->weights->config().use_maps;
      entry.scenes = loaded->scenes;
    } else {
      entry.failed = true;
      entry.reason = event.reason = ReasonOf(loaded.status());
      entry.error = event.error = std::string(loaded.status().message());
    }
    event.seconds = Seconds(start);
    {
      absl::MutexLock l(&mu_);
      weights_[v] = std::move(entry);
    }
    Record(std::move(event), notices);
    return loaded.ok();
  }

  void CleanStagingLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(scan_mu_) {
    if (options_.clean_staging_after < absl::ZeroDuration()) return;
    const absl::StatusOr<int> removed =
        store_->CleanStaleStaging(options_.clean_staging_after);
    if (!removed.ok()) {
      Log()->warn("cleaning the store's staging: {}", removed.status().ToString());
    } else if (*removed > 0) {
      Log()->info("removed {} stale staging entr{} of {}/.staging", *removed,
                  *removed == 1 ? "y" : "ies", store_->root());
    }
  }

  void ScanLocked(Notices* notices) ABSL_EXCLUSIVE_LOCKS_REQUIRED(scan_mu_) {
    const int keep = options_.keep_versions;
    absl::StatusOr<std::vector<int64_t>> listed =
        store_->ListVersions(Kind::kWeights);
    if (!listed.ok()) {  // The root vanished (unmounted?): keep serving.
      absl::MutexLock l(&mu_);
      last_reload_error_ = std::string(listed.status().message());
      return;
    }
    const std::set<int64_t> weights_listed(listed->begin(), listed->end());

    // 1. Weights: the newest `keep` good versions.
    int good = 0;
    for (auto it = listed->rbegin(); it != listed->rend() && good < keep; ++it) {
      const int64_t v = *it;
      bool known = false, loaded = false, retry = false;
      {
        absl::MutexLock l(&mu_);
        auto e = weights_.find(v);
        if (e != weights_.end()) {
          known = true;
          loaded = e->second.weights != nullptr;
          retry = e->second.failed &&
                  !(e->second.key ==
                    StatManifest(store_->VersionDir(Kind::kWeights, "", v)));
        }
      }
      if (loaded) ++good;
      if (known && !retry) continue;
      if (LoadWeights(v, notices)) ++good;
    }

    // 2. Scenes: the map series, and the scenes of map-free weights.
    std::set<std::string> scene_names;
    if (absl::StatusOr<std::vector<std::string>> s = store_->ListScenes(); s.ok())
      scene_names.insert(s->begin(), s->end());
    {
      absl::MutexLock l(&mu_);
      for (const auto& [v, w] : weights_)
        if (w.weights && !w.use_maps)
          for (const SceneInfo& info : w.scenes) scene_names.insert(info.name);
    }
    std::map<std::string, std::set<int64_t>> maps_listed;
    for (const std::string& scene : scene_names) {
      if (options_.scene_filter && !options_.scene_filter(scene)) continue;
      {
        absl::MutexLock l(&mu_);
        scenes_[scene];  // known from now on
      }
      absl::StatusOr<std::vector<int64_t>> versions =
          store_->ListVersions(Kind::kMap, scene);
      if (!versions.ok()) continue;
      maps_listed[scene].insert(versions->begin(), versions->end());
      int good_maps = 0;
      for (auto it = versions->rbegin();
           it != versions->rend() && good_maps < keep; ++it) {
        const int64_t v = *it;
        const std::string dir = store_->VersionDir(Kind::kMap, scene, v);
        {
          absl::MutexLock l(&mu_);
          const SceneEntry& se = scenes_[scene];
          auto e = se.maps.find(v);
          if (e != se.maps.end()) {
            if (e->second.servable) {
              ++good_maps;
              continue;
            }
            if (!e->second.failed) continue;  // unloaded by retention
            if (!e->second.retry && e->second.key == StatManifest(dir)) continue;
          }
        }
        if (LoadMap(scene, v, weights_listed, notices)) ++good_maps;
      }
    }

    // 3. Selection, then retention, then the swap.
    Select(notices, weights_listed, maps_listed);
  }

  // Loads map `v` of `scene` (and, on demand, its weights version).
  bool LoadMap(const std::string& scene, int64_t v,
               const std::set<int64_t>& weights_listed, Notices* notices)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(scan_mu_) {
    const auto start = std::chrono::steady_clock::now();
    MapEntry entry;
    entry.key = StatManifest(store_->VersionDir(Kind::kMap, scene, v));
    absl::StatusOr<std::shared_ptr<const Servable>> servable;
    absl::StatusOr<MapManifest> manifest = OpenMapVersion(*store_, scene, v);
    if (!manifest.ok()) {
      servable = manifest.status();
    } else {
      const int64_t wv = manifest->weights_version;
      entry.weights_version = wv;
      std::shared_ptr<const LoadedWeights> weights;
      bool weights_failed = false, weights_known = false;
      {
        absl::MutexLock l(&mu_);
        auto e = weights_.find(wv);
        if (e != weights_.end()) {
          weights_known = true;
          weights = e->second.weights;
          weights_failed = e->second.failed;
        }
      }
      if (weights == nullptr && !weights_failed && weights_listed.count(wv)) {
        // An older weights version (unloaded or never tried): load it now.
        if (LoadWeights(wv, notices)) {
          absl::MutexLock l(&mu_);
          weights = weights_[wv].weights;
        } else {
          weights_failed = true;
        }
      }
      if (weights != nullptr) {
        servable = LoadMapServable(*manifest, weights);
      } else {
        entry.retry = !weights_failed;  // weights not published (yet?)
        servable = WithReason(
            absl::FailedPreconditionError(absl::StrCat(
                "needs weights v", wv, ", which ",
                weights_failed ? "failed to load"
                : weights_known ? "is not loaded"
                                : "is not in the store")),
            "incompatible");
      }
    }
    ReloadEvent event;
    event.series = "maps/" + scene;
    event.version = v;
    event.ok = servable.ok();
    if (servable.ok()) {
      entry.servable = *servable;
    } else {
      entry.failed = true;
      entry.reason = event.reason = ReasonOf(servable.status());
      entry.error = event.error = std::string(servable.status().message());
    }
    event.seconds = Seconds(start);
    {
      absl::MutexLock l(&mu_);
      scenes_[scene].maps[v] = std::move(entry);
    }
    Record(std::move(event), notices);
    return servable.ok();
  }

  // The serving pair of `s` by the header's rule. Map-free weights serve a
  // scene only when it has no loaded map version.
  std::shared_ptr<const Servable> Choose(const std::string& name,
                                         const SceneEntry& s) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (s.pinned != 0) {
      auto it = s.maps.find(s.pinned);
      if (it != s.maps.end() && it->second.servable) return it->second.servable;
    }
    for (auto it = s.maps.rbegin(); it != s.maps.rend(); ++it)
      if (it->second.servable) return it->second.servable;
    for (auto it = weights_.rbegin(); it != weights_.rend(); ++it) {
      const WeightsEntry& w = it->second;
      if (!w.weights || w.use_maps) continue;
      for (const SceneInfo& info : w.scenes) {
        if (info.name != name) continue;
        if (s.serving && s.serving->weights == w.weights &&
            s.serving->map == nullptr)
          return s.serving;  // unchanged: keep the same pointer
        return MapFreeServable(info, w.weights);
      }
    }
    return nullptr;
  }

  void Select(Notices* notices, const std::set<int64_t>& weights_listed,
              const std::map<std::string, std::set<int64_t>>& maps_listed)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(scan_mu_) {
    const int keep = options_.keep_versions;
    // Replaced pointers die here, outside the lock (freeing may take time).
    std::vector<std::shared_ptr<const Servable>> released;
    std::vector<std::shared_ptr<const LoadedWeights>> released_weights;
    absl::MutexLock l(&mu_);
    std::set<int64_t> weights_needed;
    for (auto& [name, s] : scenes_) {
      std::shared_ptr<const Servable> next = Choose(name, s);
      const bool was = s.serving != nullptr, now = next != nullptr;
      if (next != s.serving) {
        if (next) {
          Log()->info("scene {} serves weights v{} map v{}", name,
                       next->weights_version, next->map_version);
        }
        released.push_back(std::move(s.serving));
        s.serving = std::move(next);
      }
      if (was != now) notices->scene_states.emplace_back(name, now);
      // Map retention: the newest `keep` loaded ones, the pinned, the serving.
      auto listed = maps_listed.find(name);
      int kept = 0;
      for (auto it = s.maps.rbegin(); it != s.maps.rend();) {
        MapEntry& m = it->second;
        const int64_t v = it->first;
        const bool is_serving = s.serving && s.serving->map_version == v;
        const bool pinned = s.pinned == v;
        const bool gone = listed != maps_listed.end() && !listed->second.count(v);
        if (gone && !is_serving && !pinned) {
          released.push_back(std::move(m.servable));
          it = decltype(it)(s.maps.erase(std::next(it).base()));
          continue;
        }
        if (m.servable) {
          if (kept < keep || is_serving || pinned) {
            ++kept;
            weights_needed.insert(m.weights_version);
          } else {
            Log()->info("unloading scene {} map v{}", name, v);
            released.push_back(std::move(m.servable));
          }
        }
        ++it;
      }
      if (s.serving) weights_needed.insert(s.serving->weights_version);
    }
    // Weights retention: the newest `keep` loaded ones and every one a kept
    // map or a serving pair uses.
    int kept = 0;
    for (auto it = weights_.rbegin(); it != weights_.rend();) {
      WeightsEntry& w = it->second;
      const int64_t v = it->first;
      const bool needed = weights_needed.count(v) > 0;
      if (!weights_listed.count(v) && !needed) {
        released_weights.push_back(std::move(w.weights));
        it = decltype(it)(weights_.erase(std::next(it).base()));
        continue;
      }
      if (w.weights) {
        if (kept < keep || needed) {
          ++kept;
        } else {
          Log()->info("unloading weights v{}", v);
          released_weights.push_back(std::move(w.weights));
        }
      }
      ++it;
    }
  }  // Unlocks, then frees what was released.

  SceneState StateOf(const std::string& name, const SceneEntry& s) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    SceneState st;
    st.scene = name;
    st.pinned_map_version = s.pinned;
    bool any_failed = false;
    for (const auto& [v, m] : s.maps) {
      VersionState vs;
      vs.version = v;
      vs.weights_version = m.weights_version;
      vs.loaded = m.servable != nullptr;
      vs.serving = s.serving && s.serving->map_version == v;
      vs.error = m.error;
      any_failed |= m.failed;
      st.map_versions.push_back(std::move(vs));
    }
    if (s.serving) {
      st.state = SceneLoadState::kServing;
      st.serving_weights_version = s.serving->weights_version;
      st.serving_map_version = s.serving->map_version;
      st.info = s.serving->scene;
    } else {
      st.state = any_failed ? SceneLoadState::kFailed : SceneLoadState::kLoading;
      st.info.name = name;
    }
    return st;
  }
};

ModelManager::ModelManager(std::unique_ptr<Impl> impl)
    : impl_(std::move(impl)) {}

ModelManager::~ModelManager() { Stop(); }

absl::StatusOr<std::unique_ptr<ModelManager>> ModelManager::Create(
    ManagerOptions options) {
  if (options.store_root.empty())
    return absl::InvalidArgumentError("store_root: required");
  if (options.keep_versions < 1)
    return absl::InvalidArgumentError("keep_versions: must be >= 1");
  if (options.torch_threads < 1)
    return absl::InvalidArgumentError("torch_threads: must be >= 1");
  ASSIGN_OR_RETURN(auto store,
                   store::CheckpointStore::Create({.root = options.store_root}));
  SetTorchThreads(options.torch_threads);
  return std::unique_ptr<ModelManager>(new ModelManager(
      std::make_unique<Impl>(std::move(options), std::move(store))));
}

void ModelManager::SetListener(ManagerListener* listener) {
  impl_->listener_ = listener;
}

absl::StatusOr<ReloadReport> ModelManager::Start() {
  ReloadReport report = impl_->Reload();
  if (impl_->watcher_ == nullptr &&
      (impl_->options_.use_inotify ||
       impl_->options_.poll_interval > absl::ZeroDuration())) {
    ASSIGN_OR_RETURN(
        impl_->watcher_,
        StoreWatcher::Start({.root = impl_->store_->root(),
                             .use_inotify = impl_->options_.use_inotify,
                             .poll_interval = impl_->options_.poll_interval},
                            [impl = impl_.get()] { impl->Reload(); }));
  }
  return report;
}

void ModelManager::Stop() { impl_->watcher_.reset(); }

ReloadReport ModelManager::Reload() { return impl_->Reload(); }

absl::StatusOr<std::shared_ptr<const Servable>> ModelManager::Acquire(
    const std::string& scene, int64_t map_version,
    int64_t weights_version) const {
  std::shared_ptr<const LoadedWeights> map_free;
  SceneInfo info;
  {
    absl::MutexLock l(&impl_->mu_);
    auto it = impl_->scenes_.find(scene);
    if (it == impl_->scenes_.end())
      return absl::NotFoundError(absl::StrCat("unknown scene '", scene, "'"));
    const SceneEntry& s = it->second;
    if (map_version == 0 && weights_version == 0) {
      if (s.serving) return s.serving;
      return absl::UnavailableError(absl::StrCat(
          "scene '", scene, "' has no loaded version yet (loading or failed)"));
    }
    if (map_version != 0) {
      auto m = s.maps.find(map_version);
      if (m == s.maps.end() || !m->second.servable) {
        return absl::NotFoundError(
            absl::StrCat("scene '", scene, "' map v", map_version,
                         " is not loaded; loaded: ", LoadedList(s)));
      }
      if (weights_version != 0 && m->second.weights_version != weights_version) {
        return absl::NotFoundError(absl::StrCat(
            "scene '", scene, "' map v", map_version, " pairs with weights v",
            m->second.weights_version, ", not v", weights_version));
      }
      return m->second.servable;
    }
    for (auto m = s.maps.rbegin(); m != s.maps.rend(); ++m) {
      if (m->second.servable && m->second.weights_version == weights_version)
        return m->second.servable;
    }
    auto w = impl_->weights_.find(weights_version);
    if (w != impl_->weights_.end() && w->second.weights &&
        !w->second.use_maps) {
      if (s.serving && s.serving->weights == w->second.weights) return s.serving;
      map_free = w->second.weights;
      // Scene metadata: the weights' own entry, else the serving pair's.
      bool found = false;
      for (const SceneInfo& i : w->second.scenes)
        if (i.name == scene) info = i, found = true;
      if (!found && s.serving) info = s.serving->scene, found = true;
      if (!found) {
        for (auto m = s.maps.rbegin(); m != s.maps.rend() && !found; ++m)
          if (m->second.servable) info = m->second.servable->scene, found = true;
      }
      if (!found) map_free = nullptr;
    }
    if (map_free == nullptr) {
      std::vector<int64_t> loaded;
      for (const auto& [v, e] : impl_->weights_)
        if (e.weights) loaded.push_back(v);
      return absl::NotFoundError(absl::StrCat(
          "scene '", scene, "' has no loaded map for weights v",
          weights_version, "; loaded weights: ",
          loaded.empty() ? "none" : absl::StrJoin(loaded, ", "),
          "; loaded maps: ", LoadedList(s)));
    }
  }
  return MapFreeServable(info, std::move(map_free));
}

absl::StatusOr<SceneState> ModelManager::Pin(const std::string& scene,
                                             int64_t map_version) {
  Impl::Notices notices;
  absl::StatusOr<SceneState> result;
  absl::Status refused;
  impl_->scan_mu_.Lock();
  {
    absl::MutexLock l(&impl_->mu_);
    auto it = impl_->scenes_.find(scene);
    if (it == impl_->scenes_.end()) {
      refused = absl::NotFoundError(absl::StrCat("unknown scene '", scene, "'"));
    } else if (map_version != 0) {
      auto m = it->second.maps.find(map_version);
      if (m == it->second.maps.end() || !m->second.servable) {
        refused = absl::NotFoundError(
            absl::StrCat("scene '", scene, "' map v", map_version,
                         " is not loaded; loaded: ", LoadedList(it->second)));
      }
    }
    if (refused.ok()) it->second.pinned = map_version;
  }
  if (refused.ok()) {
    impl_->ScanLocked(&notices);  // reselects (and unloads what the pin freed)
    absl::MutexLock l(&impl_->mu_);
    result = impl_->StateOf(scene, impl_->scenes_[scene]);
  } else {
    result = refused;
  }
  impl_->ReleaseScanAndDeliver(notices);
  return result;
}

absl::StatusOr<std::vector<SceneState>> ModelManager::Rollback(
    const std::string& scene) {
  std::vector<std::pair<std::string, int64_t>> targets;
  {
    absl::MutexLock l(&impl_->mu_);
    for (const auto& [name, s] : impl_->scenes_) {
      if (!scene.empty() && name != scene) continue;
      const int64_t current = s.serving ? s.serving->map_version : 0;
      int64_t target = 0;
      for (const auto& [v, m] : s.maps)
        if (m.servable && v < current) target = v;
      if (target != 0) {
        targets.emplace_back(name, target);
      } else if (!scene.empty()) {
        return absl::FailedPreconditionError(absl::StrCat(
            "scene '", scene, "' has no loaded map version older than v",
            current, " to roll back to"));
      }
    }
    if (!scene.empty() && targets.empty())
      return absl::NotFoundError(absl::StrCat("unknown scene '", scene, "'"));
  }
  std::vector<SceneState> out;
  for (const auto& [name, v] : targets) {
    ASSIGN_OR_RETURN(SceneState st, Pin(name, v));
    out.push_back(std::move(st));
  }
  return out;
}

absl::StatusOr<UploadResult> ModelManager::UploadScene(
    const SceneUpload& upload) {
  ASSIGN_OR_RETURN(PreparedUpload prepared, PrepareUpload(upload));
  if (impl_->options_.scene_filter && !impl_->options_.scene_filter(upload.scene)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "scene '", upload.scene, "' is not served by this replica (shard)"));
  }
  std::shared_ptr<const LoadedWeights> weights;
  std::vector<SceneInfo> trained;
  {
    absl::MutexLock l(&impl_->mu_);
    for (auto it = impl_->weights_.rbegin(); it != impl_->weights_.rend(); ++it) {
      if (it->second.weights && it->second.use_maps) {
        weights = it->second.weights;
        trained = it->second.scenes;
        break;
      }
    }
  }
  if (weights == nullptr) {
    return absl::FailedPreconditionError(
        "no loaded weights version with maps to encode the image with");
  }
  SceneInfo info{.name = upload.scene,
                 .height = prepared.height,
                 .width = prepared.width,
                 .scale = prepared.scale,
                 .world_from_pixel = prepared.world_from_pixel};
  if (info.scale == 0) {
    info.scale = DerivedUploadScale(*info.world_from_pixel, info.height,
                                    info.width, trained);
    if (!(info.scale >= kMinUploadScale && info.scale <= kMaxUploadScale)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "world_from_pixel: implies ", info.scale,
          " pixels per unit, outside [", kMinUploadScale, ", ",
          kMaxUploadScale, "]; give a scale or check the homography's units"));
    }
  }
  ASSIGN_OR_RETURN(auto writer,
                   impl_->store_->BeginVersion(Kind::kMap, upload.scene));
  ASSIGN_OR_RETURN(
      const auto shape,
      EncodeImageToMapFile(*weights, prepared.rgb, prepared.height,
                           prepared.width, writer->dir() + "/map.pt"));
  auto write = [&](const std::string& name,
                   const std::string& bytes) -> absl::Status {
    return WriteFile(writer->dir() + "/" + name, bytes);
  };
  RETURN_IF_ERROR(write("image.png", prepared.png));
  if (!prepared.labels_file.empty())
    RETURN_IF_ERROR(write(prepared.labels_file, prepared.labels_bytes));
  nlohmann::json metadata = {{"scene", SceneInfoToJson(info)},
                             {"weights_version", weights->version()},
                             {"source", "upload"}};
  if (!prepared.labels_file.empty()) metadata["labels"] = prepared.labels_file;
  ASSIGN_OR_RETURN(const int64_t version, writer->Commit(metadata));
  impl_->Reload();
  absl::MutexLock l(&impl_->mu_);
  const SceneEntry& s = impl_->scenes_[upload.scene];
  auto m = s.maps.find(version);
  if (m == s.maps.end() || !m->second.servable) {
    return absl::InternalError(absl::StrCat(
        "uploaded map v", version, " of '", upload.scene, "' did not load: ",
        m == s.maps.end() ? "not scanned" : m->second.error));
  }
  return UploadResult{.scene = upload.scene,
                      .map_version = version,
                      .weights_version = weights->version(),
                      .height = shape[1],
                      .width = shape[2]};
}

ManagerStatus ModelManager::GetStatus() const {
  ManagerStatus st;
  absl::MutexLock l(&impl_->mu_);
  std::set<const void*> counted;
  auto count = [&](const void* p, int64_t bytes) {
    if (p != nullptr && counted.insert(p).second) st.loaded_bytes += bytes;
  };
  std::set<int64_t> serving_weights;
  for (const auto& [name, s] : impl_->scenes_) {
    st.scenes.push_back(impl_->StateOf(name, s));
    if (s.serving) serving_weights.insert(s.serving->weights_version);
    std::vector<std::shared_ptr<const Servable>> all = {s.serving};
    for (const auto& [v, m] : s.maps) all.push_back(m.servable);
    for (const auto& sv : all) {
      if (!sv) continue;
      count(sv->weights.get(), sv->weights->bytes());
      if (sv->map) count(sv->map.get(), sv->map->bytes());
    }
  }
  for (const auto& [v, w] : impl_->weights_) {
    VersionState vs;
    vs.version = v;
    vs.loaded = w.weights != nullptr;
    vs.serving = serving_weights.count(v) > 0;
    vs.error = w.error;
    st.weights_versions.push_back(std::move(vs));
    if (w.weights) count(w.weights.get(), w.weights->bytes());
  }
  st.reloads_ok = impl_->reloads_ok_;
  st.reloads_failed = impl_->reloads_failed_;
  st.last_reload_error = impl_->last_reload_error_;
  return st;
}

}  // namespace dcm::serving
