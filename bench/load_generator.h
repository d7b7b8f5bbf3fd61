// An open-loop load generator for PredictionService.Predict: requests are
// sent at a constant arrival rate on a fixed timeline (request i at
// t0 + i / rate), asynchronously (CompletionQueue), so any number may be in
// flight; each latency is measured from the request's *scheduled* send time.
// When the sender or the server falls behind, the queueing delay is counted
// instead of hidden (no coordinated omission). The sending thread's timer
// slack is set to 1 us (Linux' default 50 us would add itself to every
// latency).
#ifndef DCM_BENCH_LOAD_GENERATOR_H_
#define DCM_BENCH_LOAD_GENERATOR_H_

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "bench/histogram.h"
#include "bench/server_timing.h"
#include "dcm/v1/dcm.grpc.pb.h"

namespace dcm::bench {

struct LoadSpec {
  // Requests per second (> 0) and how long to send them.
  double rate = 100;
  double duration_s = 5;
  // Requests are taken round-robin from here (at least one).
  std::vector<v1::PredictRequest> requests;
  // Deadline of each request after its scheduled time.
  double deadline_s = 5;
  // Requests in flight at most; a request that would exceed it is not sent
  // and counted as "CLIENT_OVERLOAD" (so a stuck server cannot exhaust the
  // client's memory). Large by default: open loop.
  int max_in_flight = 50000;
  // Ask the server for its stage times (x-dcm-timing); they arrive in each
  // Completion's `server`.
  bool server_timing = false;
};

// One completed request.
struct Completion {
  // Seconds since the run's t0.
  double scheduled_s = 0;
  double sent_s = 0;  // when StartCall ran
  double completed_s = 0;
  int code = 0;  // grpc::StatusCode
  int64_t map_version = 0;
  int64_t weights_version = 0;
  std::optional<ServerTiming> server;  // OK responses with server timing
};

struct LoadResult {
  // The timeline's origin (request 0's scheduled send time).
  std::chrono::steady_clock::time_point t0;
  // Latency from the scheduled send time, nanoseconds, OK responses only.
  LatencyHistogram latency;
  // Also for every response, whatever its code.
  LatencyHistogram latency_all;
  // Responses by gRPC code name ("OK", "RESOURCE_EXHAUSTED", ...).
  std::map<std::string, int64_t> codes;
  int64_t scheduled = 0;
  int64_t ok = 0;
  // From t0 to the last completion.
  double elapsed_s = 0;
  // Largest lag of the sender behind the timeline, seconds.
  double max_send_lag_s = 0;
  std::vector<Completion> completions;  // in completion order
};

// Runs one open-loop load against `channel`; blocks for about duration_s
// plus the time the last requests take.
LoadResult RunOpenLoop(const std::shared_ptr<grpc::Channel>& channel,
                       const LoadSpec& spec);

// The gRPC code name of `code` ("OK", "UNAVAILABLE", ...).
std::string GrpcCodeName(int code);

}  // namespace dcm::bench

#endif  // DCM_BENCH_LOAD_GENERATOR_H_
