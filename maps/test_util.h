// Test-only helpers shared by maps/*_test.cc.
#ifndef DCM_MAPS_TEST_UTIL_H_
#define DCM_MAPS_TEST_UTIL_H_

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

#include "absl/strings/str_cat.h"

namespace dcm::maps::testing_util {

// A fresh, empty directory named after the running test, removed with its
// contents on destruction.
class TestDir {
 public:
  TestDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = (std::filesystem::path(::testing::TempDir()) /
             absl::StrCat("dcm_maps_", getpid(), "_", info->test_suite_name(),
                          "_", info->name()))
                .string();
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TestDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TestDir(const TestDir&) = delete;
  TestDir& operator=(const TestDir&) = delete;

  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace dcm::maps::testing_util

#endif  // DCM_MAPS_TEST_UTIL_H_
