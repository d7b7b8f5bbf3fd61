#include "store/fs_util.h"

#include <dirent.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <system_error>

#include "absl/strings/str_cat.h"

namespace dcm::store::internal {
namespace {

DirEntry::Type TypeFromMode(mode_t mode) {
  if (S_ISDIR(mode)) return DirEntry::Type::kDirectory;
  if (S_ISREG(mode)) return DirEntry::Type::kRegular;
  if (S_ISLNK(mode)) return DirEntry::Type::kSymlink;
  return DirEntry::Type::kOther;
}

absl::Time MtimeOf(const struct stat& st) {
  return absl::FromUnixSeconds(st.st_mtim.tv_sec) +
         absl::Nanoseconds(st.st_mtim.tv_nsec);
}

}  // namespace

absl::Status ErrnoStatus(int err, absl::string_view what,
                         absl::string_view path) {
  const std::string message =
      absl::StrCat(path, ": ", what, ": ", std::strerror(err));
  switch (err) {
    case ENOENT:
      return absl::NotFoundError(message);
    case EACCES:
    case EPERM:
    case EROFS:
      return absl::PermissionDeniedError(message);
    case EEXIST:
    case ENOTEMPTY:
      return absl::AlreadyExistsError(message);
    case ENOSPC:
    case EDQUOT:
    case EFBIG:
      return absl::ResourceExhaustedError(message);
    default:
      return absl::InternalError(message);
  }
}

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return ErrnoStatus(errno, "open", path);
  std::string out;
  char chunk[1 << 16];
  while (true) {
    const ssize_t n = ::read(fd, chunk, sizeof(chunk));
    if (n == 0) break;
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      return ErrnoStatus(err, "read", path);
    }
    out.append(chunk, static_cast<size_t>(n));
  }
  ::close(fd);
  return out;
}

absl::Status FsyncPath(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return ErrnoStatus(errno, "open for fsync", path);
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) return ErrnoStatus(err, "fsync", path);
  return absl::OkStatus();
}

absl::Status RenameNoReplace(const std::string& from, const std::string& to) {
  if (::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(),
                  RENAME_NOREPLACE) == 0) {
    return absl::OkStatus();
  }
  if (errno == EINVAL || errno == ENOSYS) {
    // No RENAME_NOREPLACE here (e.g. NFS). rename(2) still fails on a
    // non-empty target directory, and our sources are never empty.
    if (::rename(from.c_str(), to.c_str()) == 0) return absl::OkStatus();
  }
  return ErrnoStatus(errno, absl::StrCat("rename from ", from), to);
}

absl::StatusOr<std::vector<DirEntry>> ListDirectory(const std::string& dir) {
  DIR* d = ::opendir(dir.c_str());
  if (d == nullptr) {
    if (errno == ENOTDIR) {
      return absl::FailedPreconditionError(
          absl::StrCat(dir, ": not a directory"));
    }
    return ErrnoStatus(errno, "opendir", dir);
  }
  std::vector<DirEntry> entries;
  errno = 0;
  while (const struct dirent* e = ::readdir(d)) {
    const std::string name = e->d_name;
    if (name == "." || name == "..") continue;
    DirEntry entry{name, DirEntry::Type::kOther};
    switch (e->d_type) {
      case DT_DIR:
        entry.type = DirEntry::Type::kDirectory;
        break;
      case DT_REG:
        entry.type = DirEntry::Type::kRegular;
        break;
      case DT_LNK:
        entry.type = DirEntry::Type::kSymlink;
        break;
      case DT_UNKNOWN: {
        struct stat st;
        if (::fstatat(::dirfd(d), e->d_name, &st, AT_SYMLINK_NOFOLLOW) == 0) {
          entry.type = TypeFromMode(st.st_mode);
        }
        break;
      }
      default:
        break;
    }
    entries.push_back(std::move(entry));
    errno = 0;
  }
  const int err = errno;
  ::closedir(d);
  if (err != 0) return ErrnoStatus(err, "readdir", dir);
  std::sort(
      entries.begin(), entries.end(),
      [](const DirEntry& a, const DirEntry& b) { return a.name < b.name; });
  return entries;
}

bool IsDirectory(const std::string& path) {
  struct stat st;
  return ::lstat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

absl::Status EnsureDirectory(const std::string& dir) {
  if (::mkdir(dir.c_str(), 0755) != 0) {
    if (errno == EEXIST && IsDirectory(dir)) return absl::OkStatus();
    return ErrnoStatus(errno, "mkdir", dir);
  }
  const std::filesystem::path parent = std::filesystem::path(dir).parent_path();
  return FsyncPath(parent.empty() ? "." : parent.string());
}

absl::Status RemoveTree(const std::string& path) {
  std::error_code ec;
  std::filesystem::remove_all(path, ec);
  if (ec) {
    return absl::InternalError(
        absl::StrCat(path, ": cannot remove: ", ec.message()));
  }
  return absl::OkStatus();
}

absl::StatusOr<absl::Time> NewestModificationTime(const std::string& path) {
  struct stat st;
  if (::lstat(path.c_str(), &st) != 0) return ErrnoStatus(errno, "lstat", path);
  absl::Time newest = MtimeOf(st);
  if (!S_ISDIR(st.st_mode)) return newest;
  std::error_code ec;
  for (auto it = std::filesystem::recursive_directory_iterator(path, ec);
       !ec && it != std::filesystem::recursive_directory_iterator();
       it.increment(ec)) {
    struct stat child;
    if (::lstat(it->path().c_str(), &child) == 0) {
      newest = std::max(newest, MtimeOf(child));
    }
  }
  if (ec) {
    return absl::InternalError(
        absl::StrCat(path, ": cannot walk: ", ec.message()));
  }
  return newest;
}

absl::StatusOr<std::unique_ptr<DirLock>> DirLock::Acquire(
    const std::string& path, bool wait) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return ErrnoStatus(errno, "open for lock", path);
  int rc;
  do {
    rc = ::flock(fd, LOCK_EX | (wait ? 0 : LOCK_NB));
  } while (rc != 0 && errno == EINTR);
  if (rc != 0) {
    const int err = errno;
    ::close(fd);
    if (err == EWOULDBLOCK) {
      return absl::UnavailableError(absl::StrCat(path, ": locked by a writer"));
    }
    if (err == ENOLCK || err == EINVAL || err == ENOTSUP) {
      return absl::UnimplementedError(absl::StrCat(
          path, ": file system has no flock: ", std::strerror(err)));
    }
    return ErrnoStatus(err, "flock", path);
  }
  return std::unique_ptr<DirLock>(new DirLock(fd));
}

DirLock::~DirLock() { ::close(fd_); }

bool DirLock::StillAt(const std::string& path) const {
  struct stat held, now;
  if (::fstat(fd_, &held) != 0 || ::lstat(path.c_str(), &now) != 0) {
    return false;
  }
  return held.st_dev == now.st_dev && held.st_ino == now.st_ino &&
         held.st_nlink > 0;
}

}  // namespace dcm::store::internal
