// Helpers of the libFuzzer targets (fuzz/README.md).
#ifndef DCM_FUZZ_FUZZ_UTIL_H_
#define DCM_FUZZ_FUZZ_UTIL_H_

#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace dcm::fuzz {

// The fuzz input as a file, for readers that take a path: one memfd per
// process, rewritten for every input, named by its /proc/self/fd path (no
// disk I/O, nothing left behind).
inline std::string AsFile(const uint8_t* data, size_t size) {
  static const int fd = [] {
    const int f = ::memfd_create("dcm-fuzz-input", MFD_CLOEXEC);
    if (f < 0) {
      std::perror("memfd_create");
      std::abort();
    }
    return f;
  }();
  if (::ftruncate(fd, 0) != 0) std::abort();
  size_t done = 0;
  while (done < size) {
    const ssize_t n = ::pwrite(fd, data + done, size - done, done);
    if (n <= 0) std::abort();
    done += static_cast<size_t>(n);
  }
  return "/proc/self/fd/" + std::to_string(fd);
}

// Aborts (a libFuzzer crash with a stack) when `condition` is false: the
// targets' property checks.
#define DCM_FUZZ_CHECK(condition)                                          \
  do {                                                                     \
    if (!(condition)) {                                                    \
      std::fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, \
                   #condition);                                            \
      std::abort();                                                        \
    }                                                                      \
  } while (0)

}  // namespace dcm::fuzz

#endif  // DCM_FUZZ_FUZZ_UTIL_H_
