#include "store/store.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <random>
#include <set>
#include <system_error>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/file.h"
#include "common/status.h"
#include "store/fs_util.h"
#include "store/sha256.h"
#include "store/version_files.h"

namespace dcm::store {
namespace {

using internal::DirEntry;
using internal::HashAndSyncFiles;
using internal::VerifyFiles;

constexpr char kStagingDir[] = ".staging";
constexpr int kMaxCommitAttempts = 64;
constexpr int kMaxNameAttempts = 16;
// Versions have at most 18 digits, so every listed name fits in int64_t.
constexpr size_t kMaxVersionDigits = 18;
constexpr int64_t kMaxVersion = 999'999'999'999'999'999;

// The innermost ScopedCommitCheck of this thread, or null.
thread_local ScopedCommitCheck* current_commit_check = nullptr;

std::string Join(absl::string_view dir, absl::string_view name) {
  return absl::StrCat(dir, "/", name);
}

absl::Status CheckSeries(Kind kind, absl::string_view scene) {
  if (kind == Kind::kWeights && !scene.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("weights take no scene, got '", scene, "'"));
  }
  if (kind == Kind::kMap && !IsValidSceneName(scene)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "invalid scene name '", scene,
        "': 1 to 64 of [A-Za-z0-9_.-], starting with a letter or digit"));
  }
  return absl::OkStatus();
}

std::string SeriesDir(const std::string& root, Kind kind,
                      absl::string_view scene) {
  return kind == Kind::kWeights ? Join(root, "weights")
                                : Join(Join(root, "maps"), scene);
}

// Returns the version a directory name stands for, or nullopt if the name is
// not a positive decimal integer without sign or leading zeros.
std::optional<int64_t> ParseVersionName(absl::string_view name) {
  if (name.empty() || name.size() > kMaxVersionDigits || name[0] == '0') {
    return std::nullopt;
  }
  int64_t value = 0;
  for (const char c : name) {
    if (c < '0' || c > '9') return std::nullopt;
    value = value * 10 + (c - '0');
  }
  return value;
}

// Returns a 64-bit random value; fresh per call, so thread-safe.
uint64_t RandomBits() {
  std::random_device device;
  return (uint64_t{device()} << 32) ^ uint64_t { device() };
}

// Returns UNAVAILABLE if the root (which may be a symlink) is no longer a
// directory, OK otherwise.
absl::Status CheckRootStillThere(const std::string& root) {
  std::error_code ec;
  if (std::filesystem::is_directory(root, ec)) return absl::OkStatus();
  return absl::UnavailableError(absl::StrCat(
      root, ": store root is missing or not a directory (unmounted?)"));
}

}  // namespace

// ---------------------------------------------------------------------------
// VersionWriter

VersionWriter::VersionWriter(std::string root, Kind kind, std::string scene,
                             std::string dir,
                             std::unique_ptr<internal::DirLock> lock)
    : root_(std::move(root)),
      kind_(kind),
      scene_(std::move(scene)),
      dir_(std::move(dir)),
      lock_(std::move(lock)) {}

ScopedCommitCheck::ScopedCommitCheck(std::function<absl::Status()> check)
    : check_(std::move(check)), outer_(current_commit_check) {
  current_commit_check = this;
}

ScopedCommitCheck::~ScopedCommitCheck() { current_commit_check = outer_; }

absl::Status ScopedCommitCheck::RunCurrent() {
  if (current_commit_check == nullptr || !current_commit_check->check_)
    return absl::OkStatus();
  return current_commit_check->check_();
}

VersionWriter::~VersionWriter() {
  if (state_ == State::kOpen) Abort().IgnoreError();
}

absl::Status VersionWriter::Abort() {
  if (state_ == State::kCommitted) {
    return absl::FailedPreconditionError(
        absl::StrCat(dir_, ": already committed"));
  }
  if (state_ == State::kAborted) return absl::OkStatus();
  state_ = State::kAborted;
  const absl::Status removed = internal::RemoveTree(dir_);
  lock_.reset();
  return removed;
}

absl::StatusOr<int64_t> VersionWriter::Commit(nlohmann::json metadata,
                                              std::optional<int64_t> version) {
  if (state_ != State::kOpen) {
    return absl::FailedPreconditionError(
        absl::StrCat(dir_, ": writer already ",
                     state_ == State::kCommitted ? "committed" : "aborted"));
  }
  if (metadata.is_null()) metadata = nlohmann::json::object();
  if (!metadata.is_object()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "metadata must be a JSON object, got ", metadata.type_name()));
  }
  if (version.has_value() && (*version < 1 || *version > kMaxVersion)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "version must be in [1, ", kMaxVersion, "], got ", *version));
  }
  Manifest manifest;
  manifest.kind = kind_;
  manifest.scene = scene_;
  manifest.created = absl::FromUnixSeconds(absl::ToUnixSeconds(absl::Now()));
  manifest.metadata = std::move(metadata);
  ASSIGN_OR_RETURN(manifest.files, HashAndSyncFiles(dir_, wrote_manifest_));

  // A vetoed commit creates nothing outside staging (not even the series
  // directory); the check runs again just before the rename.
  RETURN_IF_ERROR(ScopedCommitCheck::RunCurrent());
  // The series directory and its parents, each fsynced into its parent.
  if (kind_ == Kind::kMap) {
    RETURN_IF_ERROR(internal::EnsureDirectory(Join(root_, "maps")));
  }
  const std::string series = SeriesDir(root_, kind_, scene_);
  RETURN_IF_ERROR(internal::EnsureDirectory(series));
  const std::string staging_parent = Join(root_, kStagingDir);

  for (int attempt = 0; attempt < kMaxCommitAttempts; ++attempt) {
    int64_t latest = 0;
    ASSIGN_OR_RETURN(const std::vector<DirEntry> entries,
                     internal::ListDirectory(series));
    std::set<int64_t> taken;
    for (const DirEntry& e : entries) {
      const std::optional<int64_t> v = ParseVersionName(e.name);
      if (!v.has_value()) continue;
      taken.insert(*v);
      if (e.type == DirEntry::Type::kDirectory) latest = std::max(latest, *v);
    }
    int64_t number = latest + 1;
    if (version.has_value()) {
      number = *version;
      if (taken.count(number) > 0) {
        return absl::AlreadyExistsError(absl::StrCat(
            Join(series, absl::StrCat(number)), ": version already exists"));
      }
      if (number <= latest) {
        return absl::FailedPreconditionError(absl::StrCat(
            "version ", number, " is not above the latest version ", latest,
            " of ", series, "; versions only increase"));
      }
    }
    while (taken.count(number) > 0) ++number;  // A non-directory squats it.
    if (number > kMaxVersion) {
      return absl::OutOfRangeError(
          absl::StrCat(series, ": version numbers exhausted"));
    }

    manifest.version = number;
    ASSIGN_OR_RETURN(const std::string text, SerializeManifest(manifest));
    // Writes, fsyncs and renames the manifest, then fsyncs dir_.
    RETURN_IF_ERROR(WriteFileAtomically(Join(dir_, kManifestFileName), text));
    wrote_manifest_ = true;

    RETURN_IF_ERROR(ScopedCommitCheck::RunCurrent());
    const std::string target = Join(series, absl::StrCat(number));
    const absl::Status renamed = internal::RenameNoReplace(dir_, target);
    if (absl::IsAlreadyExists(renamed)) {
      if (version.has_value()) {
        return absl::AlreadyExistsError(absl::StrCat(
            target, ": version already exists (published concurrently)"));
      }
      continue;  // Another writer took `number`: list again.
    }
    RETURN_IF_ERROR(renamed);
    state_ = State::kCommitted;
    lock_.reset();
    // Make the rename durable: both directories it changed.
    for (const std::string& d : {series, staging_parent}) {
      const absl::Status synced = internal::FsyncPath(d);
      if (!synced.ok()) {
        return absl::InternalError(
            absl::StrCat("version ", number, " published at ", target,
                         " but not durable: ", synced.message()));
      }
    }
    return number;
  }
  return absl::AbortedError(
      absl::StrCat(series, ": lost the race for a version number ",
                   kMaxCommitAttempts, " times; retry"));
}

// ---------------------------------------------------------------------------
// CheckpointStore

absl::StatusOr<std::unique_ptr<CheckpointStore>> CheckpointStore::Create(
    Options options) {
  if (options.root.empty()) {
    return absl::InvalidArgumentError("CheckpointStore: root is empty");
  }
  std::error_code ec;
  std::filesystem::path root = std::filesystem::absolute(options.root, ec);
  if (ec) {
    return absl::InvalidArgumentError(
        absl::StrCat(options.root, ": cannot make absolute: ", ec.message()));
  }
  root = root.lexically_normal();
  std::string root_string = root.string();
  while (root_string.size() > 1 && root_string.back() == '/') {
    root_string.pop_back();
  }
  if (!std::filesystem::exists(root, ec)) {
    if (!options.create_if_missing) {
      return absl::NotFoundError(
          absl::StrCat(root_string, ": store root does not exist"));
    }
    RETURN_IF_ERROR(MakeDirectories(root_string));
  }
  if (!std::filesystem::is_directory(root, ec)) {
    return absl::FailedPreconditionError(
        absl::StrCat(root_string, ": store root is not a directory"));
  }
  return std::unique_ptr<CheckpointStore>(new CheckpointStore(root_string));
}

std::string CheckpointStore::VersionDir(Kind kind, absl::string_view scene,
                                        int64_t version) const {
  return Join(SeriesDir(root_, kind, scene), absl::StrCat(version));
}

absl::StatusOr<std::unique_ptr<VersionWriter>> CheckpointStore::BeginVersion(
    Kind kind, absl::string_view scene) {
  RETURN_IF_ERROR(CheckSeries(kind, scene));
  const std::string staging = Join(root_, kStagingDir);
  RETURN_IF_ERROR(internal::EnsureDirectory(staging));
  const std::string prefix =
      kind == Kind::kWeights ? "weights" : absl::StrCat("map-", scene);
  for (int attempt = 0; attempt < kMaxNameAttempts; ++attempt) {
    const std::string dir =
        Join(staging,
             absl::StrFormat("%s-%d-%016x", prefix, ::getpid(), RandomBits()));
    if (::mkdir(dir.c_str(), 0755) != 0) {
      if (errno == EEXIST) continue;
      return internal::ErrnoStatus(errno, "mkdir", dir);
    }
    // Blocks only while CleanStaleStaging() holds it; if it removed the
    // fresh directory meanwhile, take another name.
    auto lock = internal::DirLock::Acquire(dir, /*wait=*/true);
    std::unique_ptr<internal::DirLock> held;
    if (lock.ok()) {
      held = *std::move(lock);
      if (!held->StillAt(dir)) continue;
    } else if (!absl::IsUnimplemented(lock.status())) {
      internal::RemoveTree(dir).IgnoreError();
      if (absl::IsNotFound(lock.status())) continue;
      return lock.status();
    }
    return std::unique_ptr<VersionWriter>(new VersionWriter(
        root_, kind, std::string(scene), dir, std::move(held)));
  }
  return absl::InternalError(
      absl::StrCat(staging, ": could not create a unique staging directory"));
}

absl::StatusOr<std::vector<int64_t>> CheckpointStore::ListVersions(
    Kind kind, absl::string_view scene) const {
  RETURN_IF_ERROR(CheckSeries(kind, scene));
  auto entries = internal::ListDirectory(SeriesDir(root_, kind, scene));
  if (absl::IsNotFound(entries.status())) {
    RETURN_IF_ERROR(CheckRootStillThere(root_));
    return std::vector<int64_t>();
  }
  if (!entries.ok()) return entries.status();
  std::vector<int64_t> versions;
  for (const DirEntry& e : *entries) {
    if (e.type != DirEntry::Type::kDirectory) continue;
    if (const auto v = ParseVersionName(e.name); v.has_value()) {
      versions.push_back(*v);
    }
  }
  std::sort(versions.begin(), versions.end());
  return versions;
}

absl::StatusOr<int64_t> CheckpointStore::LatestVersion(
    Kind kind, absl::string_view scene) const {
  ASSIGN_OR_RETURN(const std::vector<int64_t> versions,
                   ListVersions(kind, scene));
  if (versions.empty()) {
    return absl::NotFoundError(
        absl::StrCat(SeriesDir(root_, kind, scene), ": no published version"));
  }
  return versions.back();
}

absl::StatusOr<std::vector<std::string>> CheckpointStore::ListScenes() const {
  auto entries = internal::ListDirectory(Join(root_, "maps"));
  if (absl::IsNotFound(entries.status())) {
    RETURN_IF_ERROR(CheckRootStillThere(root_));
    return std::vector<std::string>();
  }
  if (!entries.ok()) return entries.status();
  std::vector<std::string> scenes;
  for (const DirEntry& e : *entries) {
    if (e.type == DirEntry::Type::kDirectory && IsValidSceneName(e.name)) {
      scenes.push_back(e.name);
    }
  }
  return scenes;
}

absl::StatusOr<VerifiedVersion> CheckpointStore::OpenVersion(
    Kind kind, absl::string_view scene, int64_t version) const {
  RETURN_IF_ERROR(CheckSeries(kind, scene));
  if (version < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("version must be >= 1, got ", version));
  }
  VerifiedVersion out;
  out.dir = VersionDir(kind, scene, version);
  if (!internal::IsDirectory(out.dir)) {
    return absl::NotFoundError(
        absl::StrCat(out.dir, ": no such version directory"));
  }
  const std::string manifest_path = Join(out.dir, kManifestFileName);
  struct stat st;
  if (::lstat(manifest_path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) {
    return absl::DataLossError(
        absl::StrCat(manifest_path, ": missing (incomplete version)"));
  }
  ASSIGN_OR_RETURN(const std::string text, internal::ReadFile(manifest_path));
  auto manifest = ParseManifest(text);
  if (!manifest.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat(manifest_path, ": ", manifest.status().message()));
  }
  if (manifest->kind != kind || manifest->scene != scene ||
      manifest->version != version) {
    return absl::FailedPreconditionError(
        absl::StrCat(manifest_path, ": describes ", KindName(manifest->kind),
                     " '", manifest->scene, "' version ", manifest->version,
                     ", not ", KindName(kind), " '", scene, "' version ",
                     version, " (copied by hand?)"));
  }
  RETURN_IF_ERROR(VerifyFiles(out.dir, *manifest));
  for (const FileEntry& f : manifest->files) {
    out.files[f.path] = Join(out.dir, f.path);
  }
  out.manifest = *std::move(manifest);
  out.manifest_sha256 = Sha256Hex(text);
  return out;
}

absl::Status CheckpointStore::RemoveVersion(Kind kind, absl::string_view scene,
                                            int64_t version) {
  RETURN_IF_ERROR(CheckSeries(kind, scene));
  const std::string dir = VersionDir(kind, scene, version);
  if (version < 1 || !internal::IsDirectory(dir)) {
    return absl::NotFoundError(absl::StrCat(dir, ": no such version"));
  }
  ASSIGN_OR_RETURN(const int64_t latest, LatestVersion(kind, scene));
  if (version == latest) {
    return absl::FailedPreconditionError(absl::StrCat(
        dir,
        ": the latest version is never removed (its number would be "
        "reused)"));
  }
  const std::string staging = Join(root_, kStagingDir);
  RETURN_IF_ERROR(internal::EnsureDirectory(staging));
  // Locked so that CleanStaleStaging() leaves it to us once renamed.
  auto lock = internal::DirLock::Acquire(dir, /*wait=*/false);
  if (!lock.ok() && !absl::IsUnimplemented(lock.status())) {
    return lock.status();
  }
  const std::string trash =
      Join(staging, absl::StrFormat("trash-%s-%s-%d-%d-%016x", KindName(kind),
                                    scene, version, ::getpid(), RandomBits()));
  RETURN_IF_ERROR(internal::RenameNoReplace(dir, trash));
  RETURN_IF_ERROR(internal::FsyncPath(SeriesDir(root_, kind, scene)));
  return internal::RemoveTree(trash);
}

absl::StatusOr<int> CheckpointStore::CleanStaleStaging(
    absl::Duration older_than) {
  const std::string staging = Join(root_, kStagingDir);
  auto entries = internal::ListDirectory(staging);
  if (absl::IsNotFound(entries.status())) return 0;
  if (!entries.ok()) return entries.status();
  const absl::Time cutoff = absl::Now() - older_than;
  int removed = 0;
  absl::Status first_error;
  for (const DirEntry& e : *entries) {
    const std::string path = Join(staging, e.name);
    auto newest = internal::NewestModificationTime(path);
    if (!newest.ok() || *newest > cutoff) continue;
    if (e.type == DirEntry::Type::kDirectory) {
      // A live writer holds the lock; UNIMPLEMENTED means we cannot tell.
      auto lock = internal::DirLock::Acquire(path, /*wait=*/false);
      if (!lock.ok() || !(*lock)->StillAt(path)) continue;
      const absl::Status s = internal::RemoveTree(path);
      if (s.ok()) ++removed;
      first_error.Update(s);
    } else if (::unlink(path.c_str()) == 0) {
      ++removed;
    } else if (errno != ENOENT) {
      first_error.Update(internal::ErrnoStatus(errno, "unlink", path));
    }
  }
  if (!first_error.ok()) return first_error;
  return removed;
}

}  // namespace dcm::store
