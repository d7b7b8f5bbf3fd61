// The commit stamped into checkpoint manifests is the one the binary was
// built from (it used to be fixed when CMake configured the build tree).
#include "trainer/publish.h"

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <string>

namespace dcm::trainer {
namespace {

TEST(SourceCommitTest, IsTheCheckedOutCommit) {
  const std::string command =
      std::string("git -C '") + DCM_TEST_SOURCE_DIR +
      "' rev-parse --short=12 HEAD 2>/dev/null";
  FILE* pipe = ::popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string head;
  std::array<char, 128> buffer;
  while (std::fgets(buffer.data(), buffer.size(), pipe) != nullptr)
    head += buffer.data();
  const int status = ::pclose(pipe);
  if (status != 0 || head.empty()) GTEST_SKIP() << "not a git checkout";
  head.erase(head.find_last_not_of("\n") + 1);
  const std::string commit = SourceCommit();
  // The build this test belongs to ran at HEAD (possibly with edits).
  EXPECT_TRUE(commit == head || commit == head + "-dirty")
      << "binary says " << commit << ", the checkout is at " << head;
}

}  // namespace
}  // namespace dcm::trainer
