// POSIX helpers for the checkpoint store. Internal to dcm::store: not part of
// its API, used only by store.cc and sha256.cc.
#ifndef DCM_STORE_FS_UTIL_H_
#define DCM_STORE_FS_UTIL_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"

namespace dcm::store::internal {

// Returns a status for the errno value `err` of operation `what` on `path`.
// The code follows what the caller can do: ENOENT -> NOT_FOUND,
// EACCES/EPERM/EROFS -> PERMISSION_DENIED, EEXIST/ENOTEMPTY -> ALREADY_EXISTS,
// ENOSPC/EDQUOT -> RESOURCE_EXHAUSTED, anything else -> INTERNAL.
absl::Status ErrnoStatus(int err, absl::string_view what,
                         absl::string_view path);

// Returns the content of the regular file at `path`; errors as ErrnoStatus.
absl::StatusOr<std::string> ReadFile(const std::string& path);

// Flushes the file or directory at `path` to stable storage (open + fsync).
absl::Status FsyncPath(const std::string& path);

// Renames `from` to `to`, failing with ALREADY_EXISTS if `to` exists, on the
// same file system. Uses renameat2(RENAME_NOREPLACE); where the file system
// does not support it, falls back to rename(2), which still refuses to
// replace a non-empty directory.
absl::Status RenameNoReplace(const std::string& from, const std::string& to);

// One entry of a directory listing.
struct DirEntry {
  enum class Type { kDirectory, kRegular, kSymlink, kOther };
  std::string name;
  Type type = Type::kOther;
};

// Returns the entries of `dir` except "." and "..", sorted by name. Symlinks
// are reported as kSymlink, never followed. One readdir pass; lstat only
// where the file system does not report entry types. NOT_FOUND if `dir` does
// not exist, FAILED_PRECONDITION if it is not a directory.
absl::StatusOr<std::vector<DirEntry>> ListDirectory(const std::string& dir);

// Returns whether `path` exists and is a directory (symlinks not followed).
bool IsDirectory(const std::string& path);

// Creates directory `dir` if missing (its parent must exist) and, if it was
// created, fsyncs the parent so the new entry is durable.
absl::Status EnsureDirectory(const std::string& dir);

// Removes `path` and everything below it. OK if it does not exist.
absl::Status RemoveTree(const std::string& path);

// Returns the newest modification time of `path` and, for a directory,
// everything below it (lstat; symlinks not followed).
absl::StatusOr<absl::Time> NewestModificationTime(const std::string& path);

// An exclusive flock(2) on a directory, released on destruction (or when the
// process dies). Advisory: it only excludes other DirLock holders.
// Not thread-safe; movable only through the unique_ptr.
class DirLock {
 public:
  // Locks the directory at `path`. If `wait`, blocks until the lock is free;
  // otherwise returns UNAVAILABLE when another holder has it. Fails with
  // NOT_FOUND if `path` is missing and UNIMPLEMENTED if the file system does
  // not support locks.
  static absl::StatusOr<std::unique_ptr<DirLock>> Acquire(
      const std::string& path, bool wait);

  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;
  ~DirLock();

  // Returns whether `path` still names the locked directory (it may have
  // been removed or replaced between open and lock).
  bool StillAt(const std::string& path) const;

 private:
  explicit DirLock(int fd) : fd_(fd) {}
  const int fd_;
};

}  // namespace dcm::store::internal

#endif  // DCM_STORE_FS_UTIL_H_
