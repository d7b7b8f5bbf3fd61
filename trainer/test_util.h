// Helpers for the trainer's tests: temporary files with given content.
#ifndef DCM_TRAINER_TEST_UTIL_H_
#define DCM_TRAINER_TEST_UTIL_H_

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace dcm::trainer::testing {

// Returns a fresh empty directory under the system temp dir.
inline std::string FreshTempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("dcm_" + name + "." + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

// Writes `content` to `dir`/`name` and returns the path.
inline std::string WriteTemp(const std::string& dir, const std::string& name,
                             const std::string& content) {
  const std::string path = dir + "/" + name;
  std::filesystem::create_directories(
      std::filesystem::path(path).parent_path());
  std::ofstream(path) << content;
  return path;
}

}  // namespace dcm::trainer::testing

#endif  // DCM_TRAINER_TEST_UTIL_H_
