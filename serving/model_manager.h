// ModelManager: the server's view of the checkpoint store. It loads weights
// versions and per-scene map versions, verifies them (manifest sizes and
// sha256, tensor shapes against the network, a warm-up prediction), and
// swaps a scene's serving pair {weights vN, map vM} atomically. A request
// Acquire()s a shared_ptr<const Servable> and holds that one pair for its
// whole life; a replaced pair is freed when its last request ends. The last
// `keep_versions` good versions of every series stay loaded, so Pin and
// Rollback are instant.
//
// Selection rule (no pin): a scene serves its newest good map version whose
// weights version is loaded and good, paired with that weights version. So
// when the trainer publishes weights v2 and then maps of v2 scene by scene,
// each scene moves to {v2, its v2 map} when that map has loaded, and until
// then keeps serving its v1 pair. A version that fails to load never
// replaces anything: it is recorded (status, logs, listener) and skipped,
// and not retried until its directory changes. Staging directories are
// never looked at (the store does not list them).
//
// Weights without maps (use_maps = false, the S-GAN rows) serve the scenes
// listed in their manifest (Servable::map null, map_version 0), but only
// where a scene has no loaded map version; Acquire(scene, 0, w) with such
// weights works for any known scene. Retention also keeps the pinned and
// serving versions and every weights version a kept map uses. Design
// notes: docs/serving.md. (API unchanged from the lead's contract; fields
// of the structs below are as they were.)
//
// Logs state changes (loads, refusals, swaps, unloads) to the spdlog logger
// "loader" if it exists, else to the default logger.
//
// Thread-safe: any number of threads may call Acquire / GetStatus while one
// scan runs (scans are serialised internally); Acquire takes no lock that a
// load holds.
#ifndef DCM_SERVING_MODEL_MANAGER_H_
#define DCM_SERVING_MODEL_MANAGER_H_

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "serving/servable.h"

namespace dcm::serving {

struct ManagerOptions {
  // Checkpoint store root (must exist).
  std::string store_root;
  // Good versions kept loaded per series (weights; each scene's maps),
  // including the serving one. >= 1.
  int keep_versions = 3;
  // The watcher: inotify on the store's directories, plus a full scan every
  // poll_interval as a backstop (inotify misses events on NFS and after
  // overflow). poll_interval <= 0 disables the backstop.
  bool use_inotify = true;
  absl::Duration poll_interval = absl::Seconds(5);
  // Which scenes this replica serves (scene sharding); null = all.
  std::function<bool(const std::string& scene)> scene_filter;
  // LibTorch intra-op threads for loads and warm-ups.
  int torch_threads = 1;
  // Every scan first removes the store's staging entries (killed writers'
  // leftovers, interrupted removals) unchanged for this long and locked by
  // no live writer (CheckpointStore::CleanStaleStaging; the lock already
  // protects live writers, the age is a margin). Negative: never.
  absl::Duration clean_staging_after = absl::Minutes(10);
};

// One load attempt of one version.
struct ReloadEvent {
  // "weights" or "maps/<scene>".
  std::string series;
  int64_t version = 0;
  bool ok = false;
  // On failure, a short label for metrics: "manifest", "checksum",
  // "missing_file", "shape", "config", "warmup", "io", "incompatible".
  std::string reason;
  // On failure, the full message (names the file and what differs).
  std::string error;
  double seconds = 0.0;
};

struct ReloadReport {
  std::vector<ReloadEvent> events;
};

struct VersionState {
  int64_t version = 0;
  int64_t weights_version = 0;  // for map versions
  bool loaded = false;
  bool serving = false;
  std::string error;  // why it was refused
};

enum class SceneLoadState { kLoading, kServing, kFailed };

struct SceneState {
  std::string scene;
  SceneLoadState state = SceneLoadState::kLoading;
  int64_t serving_weights_version = 0;
  int64_t serving_map_version = 0;
  int64_t pinned_map_version = 0;  // 0 = follows the newest
  std::vector<VersionState> map_versions;  // ascending
  SceneInfo info;  // of the serving pair (name only while loading)
};

struct ManagerStatus {
  std::vector<SceneState> scenes;  // sorted by name
  std::vector<VersionState> weights_versions;  // ascending
  int64_t reloads_ok = 0;
  int64_t reloads_failed = 0;
  std::string last_reload_error;
  // Bytes of the loaded tensors (weights and maps).
  int64_t loaded_bytes = 0;
};

// A new scene's inputs (UploadScene). The image is PNG or JPEG bytes.
struct SceneUpload {
  std::string scene;
  std::optional<std::array<double, 9>> world_from_pixel;
  // Pixels per normalised unit of the network (the trainer's scale: RMS
  // step length in pixels), > 0; 0 = derived from the homography (pixels
  // per metre at the image centre x the trained scenes' metres per unit).
  double scale = 0.0;
  std::string image_bytes;
  enum class LabelFormat { kNone, kPng, kPolygonsJson };
  LabelFormat label_format = LabelFormat::kNone;
  std::string label_bytes;
};

struct UploadResult {
  std::string scene;
  int64_t map_version = 0;
  int64_t weights_version = 0;
  int64_t height = 0;
  int64_t width = 0;
};

// Told about loads and scene state changes (health, metrics, logs). Called
// from the scanning thread, never with a manager lock held; keep it quick.
class ManagerListener {
 public:
  virtual ~ManagerListener() = default;
  virtual void OnReload(const ReloadEvent& event) = 0;
  // `serving` = the scene has a ready pair.
  virtual void OnSceneState(const std::string& scene, bool serving) = 0;
};

class ModelManager {
 public:
  // NOT_FOUND if the store root is missing; INVALID_ARGUMENT for bad
  // options. Loads nothing yet.
  static absl::StatusOr<std::unique_ptr<ModelManager>> Create(
      ManagerOptions options);
  ~ModelManager();  // Stop()s

  ModelManager(const ModelManager&) = delete;
  ModelManager& operator=(const ModelManager&) = delete;

  // Must be set before Start(); not owned; may be null.
  void SetListener(ManagerListener* listener);

  // One synchronous scan (so the server is ready when it returns), then
  // starts the watcher thread. Returns the first scan's report. An empty
  // store is fine (no scene serves until something is published).
  absl::StatusOr<ReloadReport> Start();
  // Stops the watcher; Acquire keeps working on what is loaded.
  void Stop();

  // Scans the store now and loads what is new; returns when done.
  ReloadReport Reload();

  // The pair to use for a request. map_version / weights_version 0 = the
  // scene's serving pair; else that loaded version (a map version implies
  // its weights; weights alone pick the newest loaded map for them).
  // NOT_FOUND: unknown scene, or a version that is not loaded (the message
  // lists the loaded ones). UNAVAILABLE: the scene is known but no pair is
  // ready (still loading, or every version failed).
  absl::StatusOr<std::shared_ptr<const Servable>> Acquire(
      const std::string& scene, int64_t map_version = 0,
      int64_t weights_version = 0) const;

  // Serves exactly `map_version` (must be loaded and good) until unpinned;
  // 0 unpins. NOT_FOUND for an unknown scene or a version not loaded.
  absl::StatusOr<SceneState> Pin(const std::string& scene,
                                 int64_t map_version);
  // Pins `scene` (every scene when empty) to the newest loaded good map
  // version older than the serving one. FAILED_PRECONDITION when there is
  // none (the message says so); with an empty scene, scenes without an
  // older version are left as they are.
  absl::StatusOr<std::vector<SceneState>> Rollback(const std::string& scene);

  // Encodes the uploaded image with the newest good weights' MapEncoder_R,
  // publishes the map (with the scene metadata and the labels, if any) as a
  // new map version of the scene in the store, loads it and returns when
  // the scene can be predicted on. INVALID_ARGUMENT naming the field for a
  // bad scene name, homography, scale, image or labels; FAILED_PRECONDITION
  // when no weights version with maps is loaded. On any error the store is
  // left as it was.
  absl::StatusOr<UploadResult> UploadScene(const SceneUpload& upload);

  ManagerStatus GetStatus() const;

 private:
  class Impl;
  explicit ModelManager(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace dcm::serving

#endif  // DCM_SERVING_MODEL_MANAGER_H_
