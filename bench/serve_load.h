// The latency and throughput phases of `dcm-bench serve` against one
// server: open-loop loads (bench/load_generator.h), each request's server
// stage times (bench/server_timing.h), rows for the report.
#ifndef DCM_BENCH_SERVE_LOAD_H_
#define DCM_BENCH_SERVE_LOAD_H_

#include <string>

#include "absl/status/status.h"
#include "bench/serve_bench.h"
#include "bench/serve_common.h"

namespace dcm::bench {

// Latency at light load for each of o.agents, then a throughput sweep per
// agent count (stopping at the first saturated point). `mode` ("on", "off",
// "external") and `placement` ("pinned", "shared") label the rows; the CPU
// placement itself is the caller's.
absl::Status RunLoadPhases(const ServeBenchOptions& o, const std::string& mode,
                           const std::string& placement,
                           const std::string& address,
                           const std::string& metrics_address, Report& report);

// Table headers matching the rows RunLoadPhases appends.
std::string LatencyTableHeader();
std::string ThroughputTableHeader();

}  // namespace dcm::bench

#endif  // DCM_BENCH_SERVE_LOAD_H_
