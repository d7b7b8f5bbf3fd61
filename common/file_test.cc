#include "common/file.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <functional>
#include <string>

#include "absl/strings/match.h"

namespace dcm {
namespace {

std::string TempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   (name + "." + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

TEST(FileTest, AtomicWriteReplacesWholeFileAndLeavesNoTemporary) {
  const std::string dir = TempDir("dcm_file_test");
  const std::string path = dir + "/a.txt";
  ASSERT_TRUE(WriteFileAtomically(path, "first").ok());
  ASSERT_TRUE(WriteFileAtomically(path, "second, longer").ok());
  auto got = ReadFileToString(path);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(*got, "second, longer");
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    (void)entry;
    ++files;
  }
  EXPECT_EQ(files, 1);
}

// Runs `f` in a child process whose files may not grow beyond `limit` bytes
// (RLIMIT_FSIZE with SIGXFSZ ignored: writes past it fail with EFBIG, as on
// a full disk); returns what it returned as the child's exit code.
int WithFileSizeLimit(rlim_t limit, const std::function<int()>& f) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::signal(SIGXFSZ, SIG_IGN);
    const rlimit r{limit, limit};
    if (::setrlimit(RLIMIT_FSIZE, &r) != 0) ::_exit(100);
    ::_exit(f());
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 200 + WTERMSIG(status);
}

TEST(FileTest, AFullDiskIsResourceExhaustedNamingTheFile) {
  const std::string dir = TempDir("file_test_full");
  const std::string big(100000, 'x');
  ASSERT_TRUE(WriteFile(dir + "/source", big).ok());
  const int code = WithFileSizeLimit(4096, [&] {
    const absl::Status w = WriteFile(dir + "/written", big);
    const absl::Status c = CopyFile(dir + "/source", dir + "/sub/copied");
    const bool clear =
        absl::IsResourceExhausted(w) && absl::StrContains(w.message(), dir + "/written") &&
        absl::StrContains(w.message(), "File too large") && absl::IsResourceExhausted(c) &&
        absl::StrContains(c.message(), dir + "/sub/copied");
    return clear ? 0 : 1;
  });
  EXPECT_EQ(code, 0);
  // Without the limit both work and copy every byte.
  ASSERT_TRUE(CopyFile(dir + "/source", dir + "/sub/copied").ok());
  EXPECT_EQ(*ReadFileToString(dir + "/sub/copied"), big);
  EXPECT_TRUE(absl::IsNotFound(CopyFile(dir + "/missing", dir + "/x")));
  std::filesystem::remove_all(dir);
}

TEST(FileTest, MissingFileIsNotFound) {
  auto got = ReadFileToString("/nonexistent/dcm/file");
  EXPECT_EQ(got.status().code(), absl::StatusCode::kNotFound);
}

TEST(FileTest, WriteIntoMissingDirectoryFails) {
  EXPECT_FALSE(WriteFileAtomically("/nonexistent/dcm/dir/file", "x").ok());
}

TEST(FileTest, MakeDirectoriesIsIdempotent) {
  const std::string dir = TempDir("dcm_mkdir_test") + "/a/b/c";
  EXPECT_TRUE(MakeDirectories(dir).ok());
  EXPECT_TRUE(MakeDirectories(dir).ok());
  EXPECT_TRUE(std::filesystem::is_directory(dir));
}

}  // namespace
}  // namespace dcm
