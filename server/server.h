// Server: the dcm prediction service. Owns the ModelManager (store watcher
// and hot reload), the Batcher, the metrics registry and exposer, and the
// gRPC server with PredictionService, SceneAdminService, grpc.health.v1 and
// reflection.
//
// Health (server/health_service.h, not grpc++'s built-in service): "" and
// "dcm.v1.PredictionService" are NOT_SERVING until the first store scan has
// finished and SERVING afterwards until Shutdown starts (even with no scene
// loaded: the process is healthy; per-scene readiness is "scene/<name>",
// SERVING while that scene has a ready pair).
//
// Thread-safe. Typical use (server_main.cc):
//   ASSIGN_OR_RETURN(auto server, Server::Create(options));
//   ... wait for SIGTERM ...
//   server->Shutdown();
#ifndef DCM_SERVER_SERVER_H_
#define DCM_SERVER_SERVER_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "server/batcher.h"
#include "server/validation.h"
#include "serving/model_manager.h"

namespace grpc {
class CallbackServerContext;
class Server;
}

namespace dcm::server {

struct ServerOptions {
  // The checkpoint store root (required, must exist).
  std::string store_root;
  // gRPC listening address; port 0 picks a free port (see port()).
  std::string address = "127.0.0.1:50051";
  // Prometheus /metrics address; port 0 picks one; empty = no exposer.
  std::string metrics_address = "127.0.0.1:9464";
  // Hot reload (store_root is copied into it by Create).
  serving::ManagerOptions manager;
  // Dynamic batching (on_batch is set by Create).
  Batcher::Options batcher;
  RequestLimits limits;
  // Largest UploadScene payload, image + labels. Default 64 MiB.
  int64_t max_upload_bytes = int64_t{64} << 20;
  // UploadScene calls past their header at once; one more gets
  // RESOURCE_EXHAUSTED naming the limit. Each holds its payload, then runs
  // one encode (server/README.md "Uploads": ~0.7 GB above the idle server at
  // the largest accepted image). >= 1.
  int max_concurrent_uploads = 1;
  // Testing only: called on the upload thread after the map is encoded, just
  // before the store commit (which is then vetoed if the call is over).
  std::function<void(grpc::CallbackServerContext*)>
      upload_commit_hook_for_testing;
  // Answer unknown scenes with the map-free constant-velocity predictor
  // (fallback=true in the response) instead of NOT_FOUND.
  bool fallback = false;
  // Bearer token required by SceneAdminService; empty = no check.
  std::string admin_token;
  // Allows an empty admin_token on an address that is not loopback
  // (IsLoopbackAddress). Without it, Create refuses that combination:
  // anyone who reaches the port could upload, pin, roll back and reload.
  bool insecure_admin = false;
  // TLS: PEM files. Both cert and key, or neither (plaintext). With
  // tls_client_ca, clients must present a certificate signed by it (mTLS).
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;
  // Shutdown: time between flipping health to NOT_SERVING and closing the
  // port (so load balancers notice), then how long in-flight calls may take.
  absl::Duration drain_grace = absl::Seconds(1);
  absl::Duration shutdown_timeout = absl::Seconds(10);
};

class Server {
 public:
  // Builds everything, binds, runs the first store scan and returns a
  // serving server. INVALID_ARGUMENT for bad options, FAILED_PRECONDITION
  // for an unauthenticated admin service beyond loopback (no admin_token,
  // no insecure_admin), NOT_FOUND for a missing store, UNAVAILABLE when the
  // address cannot be bound.
  static absl::StatusOr<std::unique_ptr<Server>> Create(ServerOptions options);
  ~Server();  // Shutdown()s

  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // The bound gRPC port / metrics port (0 without exposer).
  int port() const { return port_; }
  int metrics_port() const { return metrics_port_; }
  // "host:port" actually bound.
  std::string address() const;

  // Graceful shutdown: flips every health status to NOT_SERVING (open Watch
  // streams receive it), waits drain_grace (calls are still served
  // meanwhile), ends the health Watch streams with UNAVAILABLE, stops
  // accepting and drains in-flight calls (at most shutdown_timeout; open
  // Watch streams do not hold it), drains the batcher and stops the store
  // watcher. Blocks; idempotent.
  void Shutdown() ABSL_LOCKS_EXCLUDED(mu_);

 private:
  class Impl;
  explicit Server(std::unique_ptr<Impl> impl);

  std::unique_ptr<Impl> impl_;
  int port_ = 0;
  int metrics_port_ = 0;
  absl::Mutex mu_;
};

}  // namespace dcm::server

#endif  // DCM_SERVER_SERVER_H_
