// Where the time of each Predict went, as the server reports it to a client
// that asks (dcm-server's "x-dcm-server-timing" trailer, server/metrics.h),
// and the per-stage quantiles dcm-bench serve prints: the p50 and p99 of
// each stage over a run, and the mean breakdown of the requests at the tail
// (latency >= the run's p99), which says what the slow requests spent their
// time on. The rest of a request's latency, client latency minus the
// server's total, is gRPC, the kernel and the client ("transport").
#ifndef DCM_BENCH_SERVER_TIMING_H_
#define DCM_BENCH_SERVER_TIMING_H_

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dcm::bench {

// Stage times of one request, microseconds.
struct ServerTiming {
  double validate = 0, queue = 0, inputs = 0, model = 0, outputs = 0,
         response = 0, total = 0;
  int batch_agents = 0;
  bool computed_inline = false;
};

// Parses a trailer value; nullopt when a stage is missing or not a number.
std::optional<ServerTiming> ParseServerTiming(std::string_view value);

// One request as the breakdown needs it (microseconds): client latency
// from the scheduled send time and from the actual send, and the server's
// stages (absent when the server did not report them).
struct TimedRequest {
  double latency_us = 0;
  double latency_from_send_us = 0;
  std::optional<ServerTiming> server;
};

// The columns of the breakdown, in order.
inline constexpr std::array<const char*, 9> kBreakdownStages = {
    "send_lag", "validate", "queue",    "inputs", "model",
    "outputs",  "response", "transport", "total"};

struct StageBreakdown {
  int requests = 0;       // with server timing
  int tail_requests = 0;  // latency >= p99
  // Per stage (kBreakdownStages order), microseconds.
  std::array<double, kBreakdownStages.size()> p50{}, p99{}, tail_mean{};
  double inline_share = 0;  // of requests computed on the gRPC thread
};

// send_lag = latency - latency_from_send (the sender's lateness);
// transport = latency_from_send - server total; total = latency. Requests
// without server timing are left out. Quantiles: nearest rank.
StageBreakdown Breakdown(const std::vector<TimedRequest>& requests);

// "a / b / c ..." of one array, microseconds as milliseconds, 3 decimals.
std::string BreakdownCell(
    const std::array<double, kBreakdownStages.size()>& values);

}  // namespace dcm::bench

#endif  // DCM_BENCH_SERVER_TIMING_H_
