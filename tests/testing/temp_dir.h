// A temporary directory for a test, removed with everything in it when the
// object is destroyed.
#ifndef DCM_TESTS_TESTING_TEMP_DIR_H_
#define DCM_TESTS_TESTING_TEMP_DIR_H_

#include <stdlib.h>

#include <filesystem>
#include <string>
#include <system_error>

namespace dcm::testing {

class TempDir {
 public:
  // Creates <system temp>/<prefix>XXXXXX.
  explicit TempDir(const std::string& prefix = "dcm_test_") {
    std::string tmpl =
        (std::filesystem::temp_directory_path() / (prefix + "XXXXXX")).string();
    path_ = ::mkdtemp(tmpl.data());
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace dcm::testing

#endif  // DCM_TESTS_TESTING_TEMP_DIR_H_
