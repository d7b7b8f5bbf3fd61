// The versioned checkpoint store: the contract between the trainer, which
// publishes network weights and per-scene context maps, and the server,
// which lists, verifies and hot-reloads them. It manages version directories
// of files and never interprets them; callers write the files (torch-saved
// weights, map images) into a staging directory it hands out.
//
//   ROOT/weights/<version>/          manifest.json + the caller's files
//   ROOT/maps/<scene>/<version>/     manifest.json + the caller's files
//   ROOT/.staging/                   unpublished versions; never listed
//
// A version is published by one rename(2) of a complete, fsynced staging
// directory, so a reader never sees half a version, and a published version
// is never modified. Layout, manifest schema and guarantees: docs/store.md.
#ifndef DCM_STORE_STORE_H_
#define DCM_STORE_STORE_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "store/manifest.h"

namespace dcm::store {

namespace internal {
class DirLock;
}  // namespace internal

// A version whose files OpenVersion() checked against its manifest.
struct VerifiedVersion {
  Manifest manifest;
  // Absolute path of the version directory.
  std::string dir;
  // Every file of the manifest: its relative path -> its absolute path.
  std::map<std::string, std::string> files;
  // SHA-256 of the manifest.json bytes: identifies the content of the
  // version (log it next to the version number).
  std::string manifest_sha256;
};

// One version being written. Obtained from CheckpointStore::BeginVersion();
// the caller writes files under dir() (any names, subdirectories allowed;
// only regular files and directories, no symlinks), closes them, and calls
// Commit(). Destroying a writer that was not committed aborts it.
//
// Not thread-safe: one thread owns a writer. Independent of the store
// object, which it may outlive.
class VersionWriter {
 public:
  VersionWriter(const VersionWriter&) = delete;
  VersionWriter& operator=(const VersionWriter&) = delete;
  // Calls Abort() unless committed; errors are ignored.
  ~VersionWriter();

  // Returns the absolute staging directory to write the files into. Valid
  // until Commit() succeeds or Abort() runs.
  const std::string& dir() const { return dir_; }
  Kind kind() const { return kind_; }
  const std::string& scene() const { return scene_; }

  // Publishes the files under dir() as a new version and returns its number.
  // Hashes every file, writes manifest.json (with `metadata`, which must be a
  // JSON object; null, as from `Commit({})`, means an empty one), fsyncs every
  // file and directory, then renames the staging directory to its version
  // number in one rename(2). Blocks for the time it takes to read every file
  // once.
  //
  // Without `version`, the number is the largest existing one + 1; if a
  // concurrent writer publishes that number first, Commit retries with the
  // next. With `version`, exactly that number is used: ALREADY_EXISTS if it
  // is taken, FAILED_PRECONDITION if it is not above the latest version
  // (numbers only increase and are never reused).
  //
  // Errors: INVALID_ARGUMENT (version outside [1, 10^18 - 1], metadata not
  // an object, no files, a symlink or special file, a top-level file named
  // manifest.json, a non-UTF-8 name or string); ALREADY_EXISTS and
  // FAILED_PRECONDITION as above; FAILED_PRECONDITION if already committed
  // or aborted; ABORTED if it lost the race for a number 64 times; I/O
  // errors as INTERNAL, RESOURCE_EXHAUSTED (disk full) or PERMISSION_DENIED.
  // On any error nothing is published and the staging directory is kept, so
  // the caller may fix the files and call Commit() again, or destroy the
  // writer. The one exception is a failed fsync after the rename, reported
  // as INTERNAL with "published" in the message: the version is then
  // visible but may not survive a power loss.
  absl::StatusOr<int64_t> Commit(nlohmann::json metadata,
                                 std::optional<int64_t> version = std::nullopt);

  // Removes the staging directory and everything in it. FAILED_PRECONDITION
  // if already committed; OK if already aborted.
  absl::Status Abort();

 private:
  friend class CheckpointStore;
  enum class State { kOpen, kCommitted, kAborted };

  VersionWriter(std::string root, Kind kind, std::string scene, std::string dir,
                std::unique_ptr<internal::DirLock> lock);

  const std::string root_;
  const Kind kind_;
  const std::string scene_;
  const std::string dir_;
  // Held while open, so CleanStaleStaging() never removes a live writer's
  // files. Null where the file system has no flock(2).
  std::unique_ptr<internal::DirLock> lock_;
  State state_ = State::kOpen;
  // Whether dir()/manifest.json is ours (from an earlier failed Commit).
  bool wrote_manifest_ = false;
};

// Lets code that does not hold a writer veto its commit at the last moment:
// while a ScopedCommitCheck lives, every VersionWriter::Commit() on the
// constructing thread calls `check` after the files are hashed (before it
// creates the series directory), and again after the manifest is written,
// just before the rename(2) that publishes; the first non-OK result is
// returned instead of publishing (nothing is published or created outside
// staging, unless the second call is the one that fails, which can leave an
// empty series directory; the staging directory is kept as for any Commit
// error, and removed when the writer is destroyed). The server uses it to drop an
// upload whose call was cancelled or whose deadline passed while the map was
// encoded. Scopes nest: the innermost check runs. Not copyable; destroy it
// on the thread that created it.
class ScopedCommitCheck {
 public:
  explicit ScopedCommitCheck(std::function<absl::Status()> check);
  ~ScopedCommitCheck();
  ScopedCommitCheck(const ScopedCommitCheck&) = delete;
  ScopedCommitCheck& operator=(const ScopedCommitCheck&) = delete;

 private:
  friend class VersionWriter;
  // OK without a check on this thread, else the innermost check's result.
  static absl::Status RunCurrent();

  std::function<absl::Status()> check_;
  ScopedCommitCheck* const outer_;
};

// A checkpoint store over one root directory.
//
//   ASSIGN_OR_RETURN(auto store, CheckpointStore::Create({.root = dir}));
//   ASSIGN_OR_RETURN(auto writer, store->BeginVersion(Kind::kMap, "eth"));
//   ... write files under writer->dir() ...
//   ASSIGN_OR_RETURN(int64_t v, writer->Commit({{"source_commit", sha}}));
//   ASSIGN_OR_RETURN(VerifiedVersion got, store->OpenVersion(Kind::kMap,
//                                                           "eth", v));
//
// Scene names follow IsValidSceneName(); weights take an empty scene.
//
// Thread-safe: the object holds only its options, so any number of threads
// may call any method. Several processes may use one root at once; what
// that guarantees (local POSIX file systems; NFS and object stores need
// care) is in docs/store.md.
class CheckpointStore {
 public:
  struct Options {
    // The store's root directory. Required. A relative path is made absolute
    // by Create().
    std::string root;
    // Whether Create() creates a missing root (and its parents). Default
    // false: a mistyped or unmounted root is NOT_FOUND, not a new empty
    // store.
    bool create_if_missing = false;
  };

  // Returns a store over `options.root`. Writes nothing unless it creates
  // the root. INVALID_ARGUMENT for an empty root, NOT_FOUND if it is missing
  // (and not to be created), FAILED_PRECONDITION if it is not a directory.
  static absl::StatusOr<std::unique_ptr<CheckpointStore>> Create(
      Options options);

  CheckpointStore(const CheckpointStore&) = delete;
  CheckpointStore& operator=(const CheckpointStore&) = delete;

  // Returns the absolute root directory.
  const std::string& root() const { return root_; }

  // Returns the directory version `version` of (kind, scene) has or would
  // have. Pure path arithmetic: checks nothing.
  std::string VersionDir(Kind kind, absl::string_view scene,
                         int64_t version) const;

  // Returns a writer for a new version of (kind, scene) with a fresh, empty,
  // unique staging directory ROOT/.staging/<kind>[-<scene>]-<pid>-<random>.
  // INVALID_ARGUMENT for a bad scene; I/O errors as in Commit().
  absl::StatusOr<std::unique_ptr<VersionWriter>> BeginVersion(
      Kind kind, absl::string_view scene = "");

  // Returns the published versions of (kind, scene), ascending: the entries
  // of the series directory that are real directories (not symlinks) named
  // by a positive decimal integer without sign or leading zeros. Anything
  // else (staging, "007", "v2", "-1", "3.tmp", files) is ignored. One
  // readdir(3), nothing opened or verified: cheap enough to poll. Empty if
  // the series has no directory yet. UNAVAILABLE if the root itself has
  // disappeared (an unmounted volume is not "no versions": keep serving).
  absl::StatusOr<std::vector<int64_t>> ListVersions(
      Kind kind, absl::string_view scene = "") const;

  // Returns the largest of ListVersions(); NOT_FOUND if there is none.
  absl::StatusOr<int64_t> LatestVersion(Kind kind,
                                        absl::string_view scene = "") const;

  // Returns the scenes that have a map series directory, sorted by name
  // (entries of ROOT/maps that are directories with a valid scene name). A
  // listed scene may have no versions yet. UNAVAILABLE as ListVersions().
  absl::StatusOr<std::vector<std::string>> ListScenes() const;

  // Returns version `version` of (kind, scene) after checking it: the
  // manifest parses and names this kind, scene and version, every listed
  // file exists as a regular file with the listed size and sha256, and
  // nothing else is in the directory (no unlisted file, directory or
  // symlink). Reads every file once; writes nothing. Errors:
  //   INVALID_ARGUMENT     bad scene or version < 1;
  //   NOT_FOUND            no such version directory;
  //   DATA_LOSS            manifest.json missing, a file missing, truncated,
  //                        grown, corrupt (sha256 differs) or unlisted; the
  //                        message names the file and what differs;
  //   FAILED_PRECONDITION  manifest not JSON, a field invalid (the message
  //                        names it), format newer than this reader, or
  //                        kind/scene/version not those of the directory.
  // The check holds for the bytes read here; a published version is never
  // modified by the store, so re-reading the files by path is safe unless a
  // person or RemoveVersion() touches the directory.
  absl::StatusOr<VerifiedVersion> OpenVersion(Kind kind,
                                              absl::string_view scene,
                                              int64_t version) const;

  // Removes a published version (for retention): renames it into .staging
  // (so it disappears from listings in one step), then deletes it.
  // FAILED_PRECONDITION for the latest version of the series, which is never
  // removed so that its number cannot be reused; NOT_FOUND if absent. Do not
  // remove a version a server may still be loading. An error after the
  // rename leaves the files under .staging for CleanStaleStaging().
  absl::Status RemoveVersion(Kind kind, absl::string_view scene,
                             int64_t version);

  // Removes entries of ROOT/.staging (left by killed writers or interrupted
  // removals) whose newest modification time, over the entry and everything
  // in it, is at least `older_than` ago. Never removes a directory locked by
  // a live VersionWriter, nor anything outside .staging. Where the file
  // system has no flock(2), removes nothing (it cannot tell a live writer).
  // Returns the number of entries removed; on an I/O error keeps going and
  // returns the first error.
  absl::StatusOr<int> CleanStaleStaging(absl::Duration older_than);

 private:
  explicit CheckpointStore(std::string root) : root_(std::move(root)) {}

  const std::string root_;
};

}  // namespace dcm::store

#endif  // DCM_STORE_STORE_H_
