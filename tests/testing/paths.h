// Where tests find the source tree, the built binaries and the real data.
// Each is the environment variable of the same name if set, else the path
// CMake compiled in (dcm_add_test defines DCM_TEST_*).
#ifndef DCM_TESTS_TESTING_PATHS_H_
#define DCM_TESTS_TESTING_PATHS_H_

#include <cstdlib>
#include <string>

namespace dcm::testing {

inline std::string EnvOr(const char* name, const char* fallback) {
  const char* value = std::getenv(name);
  return value != nullptr && *value != '\0' ? std::string(value)
                                            : std::string(fallback);
}

// The repository root (DCM_SOURCE_DIR).
inline std::string SourceDir() {
  return EnvOr("DCM_SOURCE_DIR", DCM_TEST_SOURCE_DIR);
}

// The directory of the built binaries (DCM_BIN_DIR).
inline std::string BinDir() { return EnvOr("DCM_BIN_DIR", DCM_TEST_BIN_DIR); }

// The real ETH/UCY data root (DCM_ETHUCY_ROOT); tests skip when absent.
inline std::string EthUcyRoot() {
  return EnvOr("DCM_ETHUCY_ROOT", DCM_TEST_ETHUCY_ROOT);
}

}  // namespace dcm::testing

#endif  // DCM_TESTS_TESTING_PATHS_H_
