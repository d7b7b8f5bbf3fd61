// EWAP H.txt: a 3x3 world_from_pixel matrix (common/homography.h
// Homography::ReadFile). A homography it accepts maps pixels to finite
// points and back.
#include <cmath>

#include "common/homography.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto h = dcm::Homography::ReadFile(dcm::fuzz::AsFile(data, size),
                                           dcm::PixelOrder::kColRow);
  if (h.ok()) {
    DCM_FUZZ_CHECK(h->world_from_pixel().allFinite());
  }
  return 0;
}
