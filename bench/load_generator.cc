#include "bench/load_generator.h"

#include <sys/prctl.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "absl/status/status.h"
#include "server/timing_metadata.h"

namespace dcm::bench {
namespace {

using Clock = std::chrono::steady_clock;

struct Call {
  Clock::time_point scheduled;
  Clock::time_point sent;
  grpc::ClientContext context;
  v1::PredictResponse response;
  grpc::Status status;
  std::unique_ptr<grpc::ClientAsyncResponseReader<v1::PredictResponse>> rpc;
};

}  // namespace

std::string GrpcCodeName(int code) {
  if (code == -1) return "CLIENT_OVERLOAD";
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
}

LoadResult RunOpenLoop(const std::shared_ptr<grpc::Channel>& channel,
                       const LoadSpec& spec) {
  LoadResult result;
  if (spec.requests.empty() || spec.rate <= 0) return result;
  auto stub = v1::PredictionService::NewStub(channel);
  grpc::CompletionQueue cq;
  const int64_t total =
      std::max<int64_t>(1, static_cast<int64_t>(spec.rate * spec.duration_s));
  const auto interval = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / spec.rate));
  const auto deadline = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(spec.deadline_s));
  std::atomic<int64_t> in_flight{0};
  std::atomic<bool> sending_done{false};
  std::atomic<bool> shut_down{false};
  const auto shutdown_once = [&] {
    if (!shut_down.exchange(true)) cq.Shutdown();
  };
  const Clock::time_point t0 = Clock::now() + std::chrono::milliseconds(20);
  result.t0 = t0;
  const auto seconds = [t0](Clock::time_point t) {
    return std::chrono::duration<double>(t - t0).count();
  };

  // The receiver: one thread drains the completion queue.
  std::thread receiver([&] {
    void* tag = nullptr;
    bool ok = false;
    while (cq.Next(&tag, &ok)) {
      std::unique_ptr<Call> call(static_cast<Call*>(tag));
      const Clock::time_point now = Clock::now();
      const uint64_t ns = static_cast<uint64_t>(
          std::chrono::duration_cast<std::chrono::nanoseconds>(now -
                                                               call->scheduled)
              .count());
      const int code = static_cast<int>(call->status.error_code());
      result.latency_all.Record(ns);
      if (code == 0) {
        result.latency.Record(ns);
        ++result.ok;
      }
      ++result.codes[GrpcCodeName(code)];
      Completion completion{seconds(call->scheduled), seconds(call->sent),
                            seconds(now), code, call->response.map_version(),
                            call->response.weights_version(), std::nullopt};
      if (code == 0 && spec.server_timing) {
        const auto& trailers = call->context.GetServerTrailingMetadata();
        const auto it = trailers.find(server::kServerTimingKey);
        if (it != trailers.end()) {
          completion.server = ParseServerTiming(
              std::string_view(it->second.data(), it->second.size()));
        }
      }
      result.completions.push_back(completion);
      result.elapsed_s = seconds(now);
      in_flight.fetch_sub(1);
      if (sending_done.load() && in_flight.load() == 0) shutdown_once();
    }
  });

  // The sender: this thread, on the fixed timeline.
  prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
  int64_t overload = 0;
  for (int64_t i = 0; i < total; ++i) {
    const Clock::time_point scheduled = t0 + i * interval;
    std::this_thread::sleep_until(scheduled);
    result.max_send_lag_s =
        std::max(result.max_send_lag_s,
                 std::chrono::duration<double>(Clock::now() - scheduled).count());
    if (in_flight.load() >= spec.max_in_flight) {
      ++overload;
      continue;
    }
    auto call = std::make_unique<Call>();
    call->scheduled = scheduled;
    // gRPC deadlines are system_clock times.
    call->context.set_deadline(std::chrono::system_clock::now() +
                               (scheduled + deadline - Clock::now()));
    if (spec.server_timing) call->context.AddMetadata(server::kServerTimingRequestKey, "1");
    call->rpc = stub->PrepareAsyncPredict(
        &call->context, spec.requests[i % spec.requests.size()], &cq);
    in_flight.fetch_add(1);
    call->sent = Clock::now();
    call->rpc->StartCall();
    Call* raw = call.release();
    raw->rpc->Finish(&raw->response, &raw->status, raw);
  }
  result.scheduled = total;
  sending_done.store(true);
  // If everything already completed, the receiver is blocked in Next with
  // nothing to come: shut the queue down here.
  if (in_flight.load() == 0) shutdown_once();
  receiver.join();
  if (overload > 0) result.codes[GrpcCodeName(-1)] += overload;
  return result;
}

}  // namespace dcm::bench
