// The dcm CLI's track files, CSV and JSON, and its homography text
// (client/inputs.h). Every accepted track point is finite.
#include <cmath>

#include "client/inputs.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  for (const auto& tracks : {dcm::client::ParseTracksCsv(text, "fuzz.csv"),
                             dcm::client::ParseTracksJson(text, "fuzz.json")}) {
    if (!tracks.ok()) continue;
    for (const auto& t : *tracks)
      for (const auto& p : t.observed)
        DCM_FUZZ_CHECK(std::isfinite(p.x) && std::isfinite(p.y));
  }
  (void)dcm::client::ParseHomography(text, "fuzz.txt");
  return 0;
}
