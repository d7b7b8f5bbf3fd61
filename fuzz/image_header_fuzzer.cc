// The upload's PNG/JPEG header reader (serving/image_header.h), which runs
// on every UploadScene image and PNG label before any decoder.
#include "fuzz/fuzz_util.h"
#include "serving/image_header.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto h = dcm::serving::ReadImageHeader(
      absl::string_view(reinterpret_cast<const char*>(data), size));
  if (h.ok()) {
    DCM_FUZZ_CHECK(h->width > 0 && h->height > 0);
    DCM_FUZZ_CHECK(h->channels >= 1 && h->channels <= 4);
  }
  return 0;
}
