// The 4-column text files (frame ped x y) of the Social GAN protocol
// (trainer/readers.h ReadSganText).
#include <cmath>

#include "fuzz/fuzz_util.h"
#include "trainer/readers.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto records = dcm::trainer::ReadSganText(dcm::fuzz::AsFile(data, size));
  if (records.ok()) {
    for (const auto& r : *records) {
      DCM_FUZZ_CHECK(std::isfinite(r.position.x) && std::isfinite(r.position.y));
    }
  }
  return 0;
}
