// dcm-server as a child process on 127.0.0.1, for the benchmarks and the
// end-to-end tests of the binaries: the server picks its ports (read back
// from --port-file and its "metrics on" log line), its stdout and stderr go
// to files, and Stop() (or the destructor) sends SIGTERM, then SIGKILL.
// No LibTorch, no gRPC.
#ifndef DCM_BENCH_SERVER_PROCESS_H_
#define DCM_BENCH_SERVER_PROCESS_H_

#include <sys/types.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace dcm::bench {

struct ServerProcessOptions {
  // Path of the dcm-server binary.
  std::string binary;
  // --store.
  std::string store;
  // <log_prefix>.out, <log_prefix>.err and <log_prefix>.port are written.
  std::string log_prefix;
  // --drain-grace: seconds between SIGTERM and closing the port (0 stops
  // fast; the server's own default is for load balancers).
  double drain_grace_s = 0;
  // Further flags (not --store, --address, --port-file, --metrics-address
  // or --drain-grace, which are set from the fields above).
  std::vector<std::string> flags;
};

class ServerProcess {
 public:
  // Starts the server and returns at once (see WaitUntilServing).
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Spawn(
      ServerProcessOptions options);
  // Spawn, then WaitUntilServing(timeout).
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      ServerProcessOptions options, absl::Duration timeout = absl::Seconds(60));

  // Stop().
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Waits until the server has bound its gRPC and metrics ports (its first
  // store scan is done then) and fills address() and metrics_address().
  // INTERNAL with the log if it exits first, DEADLINE_EXCEEDED after
  // `timeout`.
  absl::Status WaitUntilServing(absl::Duration timeout);

  // Waits at most `timeout` for the process to exit; returns its wait status
  // (WIFEXITED etc.), nullopt if it is still running.
  std::optional<int> WaitForExit(absl::Duration timeout);
  bool Running();
  // SIGTERM, SIGKILL if it has not exited after `grace`; waits for it.
  void Stop(absl::Duration grace = absl::Seconds(20));

  // -1 once the process has been reaped.
  pid_t pid() const { return pid_; }
  // "127.0.0.1:<port>" of gRPC and of /metrics (after WaitUntilServing).
  const std::string& address() const { return address_; }
  int port() const { return port_; }
  const std::string& metrics_address() const { return metrics_address_; }
  // Seconds from Spawn to serving.
  double startup_seconds() const { return startup_s_; }
  // VmRSS of the process in bytes (0 if unknown).
  int64_t RssBytes() const;
  // Its stdout (the log) followed by its stderr.
  std::string Log() const;

 private:
  ServerProcess() = default;

  ServerProcessOptions options_;
  pid_t pid_ = -1;
  absl::Time spawned_;
  std::string address_;
  int port_ = 0;
  std::string metrics_address_;
  double startup_s_ = 0;
};

}  // namespace dcm::bench

#endif  // DCM_BENCH_SERVER_PROCESS_H_
