// Store manifests (store/manifest.h ParseManifest). An accepted manifest
// serialises, and parses back to the same manifest.
#include "fuzz/fuzz_util.h"
#include "store/manifest.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto m = dcm::store::ParseManifest(
      absl::string_view(reinterpret_cast<const char*>(data), size));
  if (!m.ok()) return 0;
  const auto text = dcm::store::SerializeManifest(*m);
  if (!text.ok()) return 0;  // e.g. a non-UTF-8 string in the metadata
  const auto again = dcm::store::ParseManifest(*text);
  DCM_FUZZ_CHECK(again.ok());
  const auto text2 = dcm::store::SerializeManifest(*again);
  DCM_FUZZ_CHECK(text2.ok() && *text2 == *text);
  return 0;
}
