// MetricsHttpServer: a minimal HTTP/1.0 endpoint serving GET /metrics in the
// Prometheus text format. It replaces prometheus::Exposer, whose civetweb
// threads cannot start in a process that links LibTorch: civetweb creates
// them with a small fixed stack that libtorch's static TLS does not fit in
// (pthread_create fails, "Cannot create threads").
//
// One thread; requests are answered one at a time (scrapes are rare).
// Thread-safe: the body callback runs on that thread.
#ifndef DCM_SERVER_METRICS_HTTP_H_
#define DCM_SERVER_METRICS_HTTP_H_

#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace dcm::server {

// Returns whether the HTTP request head `head` (what arrived of it, at most
// 8 KiB) asks for the metrics: its request line, up to the first CR or LF,
// is "GET /metrics" or "GET /metrics?<query>", then a space or the end.
// Anything else (other methods, paths, "/metricsX", binary junk) is false.
// Pure and total (fuzzed by fuzz/metrics_request_fuzzer.cc).
bool IsMetricsRequest(absl::string_view head);

class MetricsHttpServer {
 public:
  // Binds `address` ("host:port", IPv4; port 0 picks one) and starts
  // serving `body()` at /metrics (404 elsewhere). UNAVAILABLE when the
  // address cannot be bound, INVALID_ARGUMENT when it does not parse.
  static absl::StatusOr<std::unique_ptr<MetricsHttpServer>> Start(
      const std::string& address, std::function<std::string()> body);
  // Stops and joins the thread.
  ~MetricsHttpServer();

  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;

  int port() const { return port_; }

 private:
  MetricsHttpServer(int listen_fd, int wake_fd, int port,
                    std::function<std::string()> body);
  void Run();
  void Serve(int fd);

  const int listen_fd_;
  const int wake_fd_;
  const int port_;
  const std::function<std::string()> body_;
  std::thread thread_;
};

}  // namespace dcm::server

#endif  // DCM_SERVER_METRICS_HTTP_H_
