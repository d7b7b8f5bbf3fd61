#include "common/file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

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
