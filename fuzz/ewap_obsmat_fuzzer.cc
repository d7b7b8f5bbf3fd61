// EWAP obsmat.txt (trainer/readers.h ReadEwapObsmat).
#include <cmath>

#include "fuzz/fuzz_util.h"
#include "trainer/readers.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto records = dcm::trainer::ReadEwapObsmat(dcm::fuzz::AsFile(data, size));
  if (records.ok()) {
    for (const auto& r : *records) {
      DCM_FUZZ_CHECK(std::isfinite(r.position.x) && std::isfinite(r.position.y));
    }
  }
  return 0;
}
