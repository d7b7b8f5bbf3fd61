// Runs a command line in a shell and captures its exit code, stdout and
// stderr, for end-to-end tests of the binaries.
#ifndef DCM_TESTS_TESTING_COMMAND_H_
#define DCM_TESTS_TESTING_COMMAND_H_

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "tests/testing/paths.h"

namespace dcm::testing {

struct CommandResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

// Runs `command` with /bin/sh; blocks until it exits.
inline CommandResult RunCommand(const std::string& command) {
  static int counter = 0;
  const std::string err_path = (std::filesystem::temp_directory_path() /
                                ("dcm_cmd_err." + std::to_string(::getpid()) +
                                 "." + std::to_string(counter++)))
                                   .string();
  CommandResult result;
  FILE* pipe = ::popen((command + " 2>" + err_path).c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0)
    result.out.append(buffer, n);
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream err(err_path);
  std::stringstream ss;
  ss << err.rdbuf();
  result.err = ss.str();
  std::filesystem::remove(err_path);
  return result;
}

// Returns the path of binary `name` in the build's bin/ directory.
inline std::string BinaryPath(const std::string& name) {
  return BinDir() + "/" + name;
}

}  // namespace dcm::testing

#endif  // DCM_TESTS_TESTING_COMMAND_H_
