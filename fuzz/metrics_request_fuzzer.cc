// The /metrics endpoint's request parsing (server/metrics_http.h
// IsMetricsRequest): the head as read, at most 8 KiB.
#include "absl/strings/match.h"
#include "fuzz/fuzz_util.h"
#include "server/metrics_http.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size > 8192) size = 8192;
  const absl::string_view head(reinterpret_cast<const char*>(data), size);
  if (dcm::server::IsMetricsRequest(head)) {
    DCM_FUZZ_CHECK(absl::StartsWith(head, "GET /metrics"));
  }
  return 0;
}
