#include "common/file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"

namespace dcm {
namespace {

absl::Status ErrnoError(const std::string& what, const std::string& path) {
  const int err = errno;
  const std::string message =
      absl::StrCat(path, ": ", what, ": ", std::strerror(err));
  if (err == ENOSPC || err == EDQUOT || err == EFBIG)
    return absl::ResourceExhaustedError(message);
  return absl::InternalError(message);
}

// Writes all of `data` to `fd` (the file `path`), retrying on EINTR.
absl::Status WriteAll(int fd, const char* data, size_t size,
                      const std::string& path) {
  size_t written = 0;
  while (written < size) {
    const ssize_t n = ::write(fd, data + written, size - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      return ErrnoError("write", path);
    }
    written += static_cast<size_t>(n);
  }
  return absl::OkStatus();
}

absl::Status FsyncPath(const std::string& path, int flags) {
  const int fd = ::open(path.c_str(), flags);
  if (fd < 0) return ErrnoError("open for fsync", path);
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return ErrnoError("fsync", path);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::string> ReadFileToString(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat(path, ": read failed"));
  return ss.str();
}

absl::Status WriteFile(const std::string& path, std::string_view contents) {
  const int fd =
      ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return ErrnoError("create", path);
  absl::Status s = WriteAll(fd, contents.data(), contents.size(), path);
  if (::close(fd) != 0 && s.ok()) s = ErrnoError("close", path);
  return s;
}

absl::Status CopyFile(const std::string& from, const std::string& to) {
  const std::filesystem::path parent = std::filesystem::path(to).parent_path();
  if (!parent.empty()) {
    absl::Status made = MakeDirectories(parent.string());
    if (!made.ok()) return made;
  }
  const int in = ::open(from.c_str(), O_RDONLY | O_CLOEXEC);
  if (in < 0) {
    if (errno == ENOENT)
      return absl::NotFoundError(absl::StrCat(from, ": no such file"));
    return ErrnoError("open", from);
  }
  const int out = ::open(to.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (out < 0) {
    const absl::Status s = ErrnoError("create", to);
    ::close(in);
    return s;
  }
  absl::Status s;
  std::string chunk(1 << 20, '\0');
  while (s.ok()) {
    const ssize_t n = ::read(in, chunk.data(), chunk.size());
    if (n == 0) break;
    if (n < 0) {
      if (errno == EINTR) continue;
      s = ErrnoError("read", from);
      break;
    }
    s = WriteAll(out, chunk.data(), static_cast<size_t>(n), to);
  }
  ::close(in);
  if (::close(out) != 0 && s.ok()) s = ErrnoError("close", to);
  return s;
}

absl::Status WriteFileAtomically(const std::string& path,
                                 std::string_view contents) {
  const std::filesystem::path target(path);
  const std::filesystem::path dir = target.has_parent_path()
                                        ? target.parent_path()
                                        : std::filesystem::path(".");
  const std::string tmp =
      (dir / absl::StrCat(".", target.filename().string(), ".tmp.", ::getpid()))
          .string();
  const int fd =
      ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return ErrnoError("create", tmp);
  if (absl::Status s = WriteAll(fd, contents.data(), contents.size(), tmp);
      !s.ok()) {
    ::close(fd);
    ::unlink(tmp.c_str());
    return s;
  }
  if (::fsync(fd) != 0) {
    const absl::Status s = ErrnoError("fsync", tmp);
    ::close(fd);
    ::unlink(tmp.c_str());
    return s;
  }
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const absl::Status s = ErrnoError("rename", path);
    ::unlink(tmp.c_str());
    return s;
  }
  return FsyncPath(dir.string(), O_RDONLY | O_DIRECTORY);
}

absl::Status MakeDirectories(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec)
    return absl::InternalError(
        absl::StrCat(dir, ": cannot create directory: ", ec.message()));
  return absl::OkStatus();
}

}  // namespace dcm
