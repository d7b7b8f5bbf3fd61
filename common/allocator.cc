#include "common/allocator.h"

#include <malloc.h>

#include <cstdlib>
#include <cstring>

#include "absl/strings/str_cat.h"

namespace dcm {

std::string TuneAllocatorForTensors() {
  const char* mode = std::getenv("DCM_MALLOC");
  if (mode != nullptr && std::strcmp(mode, "glibc") == 0)
    return "malloc: glibc defaults (DCM_MALLOC=glibc)";
  const bool ok = mallopt(M_MMAP_MAX, 0) == 1 &&
                  mallopt(M_TRIM_THRESHOLD, static_cast<int>(kTrimThreshold)) == 1 &&
                  mallopt(M_TOP_PAD, static_cast<int>(kTopPad)) == 1;
  return absl::StrCat("malloc: glibc, no mmap, trim threshold ",
                      kTrimThreshold >> 20, " MiB, top pad ",
                      kTopPad >> 20, " MiB", ok ? "" : " (mallopt refused a setting)");
}

}  // namespace dcm
