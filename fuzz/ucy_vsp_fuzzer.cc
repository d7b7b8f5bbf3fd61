// UCY .vsp splines (trainer/readers.h ReadVsp), then SampleVsp at the
// trainer's step (10 frames) when the file spans a bounded number of frames
// (sampling cost grows with the span, which a file may make arbitrary).
#include "fuzz/fuzz_util.h"
#include "trainer/readers.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto vsp = dcm::trainer::ReadVsp(dcm::fuzz::AsFile(data, size));
  if (!vsp.ok()) return 0;
  int64_t span = 0;
  for (const auto& spline : vsp->splines) {
    if (spline.empty()) continue;
    const int64_t a = spline.front().frame, b = spline.back().frame;
    if (b < a || b - a > 100000) return 0;
    span += b - a;
    if (span > 1000000) return 0;
  }
  const auto records = dcm::trainer::SampleVsp(*vsp, 10, 360, 288);
  (void)records;
  return 0;
}
