// dcm::client::Client: the C++ client of the dcm prediction service
// (proto/dcm/v1/dcm.proto) with per-call deadlines, retries on UNAVAILABLE,
// a bearer token for the admin calls and TLS / mTLS from certificate files.
//
// Every method returns the server's answer or an absl::Status with the gRPC
// code and message unchanged (FromGrpcStatus). Unary calls and uploads are
// retried on UNAVAILABLE only (capped exponential backoff with jitter,
// client/retry.h), all attempts within the one call deadline; every other
// code is returned at once.
//
// Thread-safe: one Client may be used from many threads at once. A
// PredictSession is used from one thread at a time.
#ifndef DCM_CLIENT_CLIENT_H_
#define DCM_CLIENT_CLIENT_H_

#include <grpcpp/grpcpp.h>

#include <array>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "client/retry.h"
#include "dcm/v1/dcm.grpc.pb.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace dcm::client {

using HealthStatus = ::grpc::health::v1::HealthCheckResponse::ServingStatus;

struct TlsOptions {
  // Use TLS. Implied by a non-empty root_ca_file.
  bool enabled = false;
  // PEM file of the CA that signed the server certificate; empty = the
  // system roots.
  std::string root_ca_file;
  // PEM client certificate chain and private key for mTLS (both or none).
  std::string cert_file;
  std::string key_file;
  // Name the server certificate must carry when it differs from the host of
  // `address` (e.g. "localhost" when dialling 127.0.0.1). Empty = the host.
  std::string server_name;
};

struct ClientOptions {
  // host:port of dcm-server.
  std::string address = "127.0.0.1:50051";
  // Deadline of one call, covering every retry of it. Streams (PredictStream,
  // HealthWatch) have no deadline.
  absl::Duration deadline = absl::Seconds(10);
  RetryOptions retry;
  // Sent as "authorization: Bearer <token>" on the SceneAdminService calls;
  // empty = none.
  std::string token;
  TlsOptions tls;
};

// Converts with the same code and message.
absl::Status FromGrpcStatus(const ::grpc::Status& status);

// What UploadScene sends: file paths, read by the client.
struct SceneUploadFiles {
  std::string scene;
  // Reference image (PNG or JPEG).
  std::string image_path;
  // Row-major world_from_pixel; absent = no homography (then scale > 0).
  std::optional<std::array<double, 9>> world_from_pixel;
  // Pixels per metre; 0 = the server derives it from the homography.
  double scale = 0.0;
  // Optional labels: a PNG (walkable 255, obstacle 0, unknown 128) or a
  // polygons JSON file (docs/labels.md). At most one.
  std::string labels_png_path;
  std::string polygons_json_path;
};

// Bytes per image / labels chunk of an upload.
inline constexpr size_t kUploadChunkBytes = 64 * 1024;

// One PredictStream call: send a step, receive its prediction.
// Not thread-safe. The destructor cancels the stream if Finish() was not
// called.
class PredictSession {
 public:
  ~PredictSession();
  PredictSession(const PredictSession&) = delete;
  PredictSession& operator=(const PredictSession&) = delete;

  // Sends one step and blocks until the server answers it. When the stream
  // has ended (the server rejected a step, or the connection broke), returns
  // the stream's final status (never OK).
  absl::StatusOr<v1::StreamPrediction> Step(const v1::StreamStep& step);

  // Half-closes, drains and returns the stream's final status. Idempotent.
  absl::Status Finish();

 private:
  friend class Client;
  PredictSession() = default;

  ::grpc::ClientContext context_;
  std::unique_ptr<
      ::grpc::ClientReaderWriter<v1::StreamStep, v1::StreamPrediction>>
      stream_;
  bool finished_ = false;
  absl::Status final_status_;
};

class Client {
 public:
  // Builds the channel (no connection yet; the first call connects).
  // NOT_FOUND / INVALID_ARGUMENT for unreadable certificate files or a cert
  // without its key.
  static absl::StatusOr<std::unique_ptr<Client>> Create(ClientOptions options);

  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  const ClientOptions& options() const { return options_; }

  // PredictionService.
  absl::StatusOr<v1::PredictResponse> Predict(
      const v1::PredictRequest& request);
  // Opens a PredictStream. The first Step must name the scene; `scene`,
  // when given, also goes in the x-dcm-scene header, so a router in front
  // of scene shards sends the whole stream to the shard that owns it.
  absl::StatusOr<std::unique_ptr<PredictSession>> OpenPredictStream(
      const std::string& scene = "");
  absl::StatusOr<v1::GetStatusResponse> GetStatus();

  // SceneAdminService (with the token when set).
  // Reads the files (NOT_FOUND naming a missing one; INVALID_ARGUMENT for
  // both label kinds), sends the header chunk and then the image and label
  // bytes in chunks of kUploadChunkBytes.
  absl::StatusOr<v1::UploadSceneResponse> UploadScene(
      const SceneUploadFiles& files);
  // The same from bytes already in memory.
  absl::StatusOr<v1::UploadSceneResponse> UploadSceneBytes(
      const v1::SceneHeader& header, const std::string& image_bytes,
      const std::string& label_bytes);
  absl::StatusOr<v1::ListScenesResponse> ListScenes();
  // Empty scene: the weights versions only.
  absl::StatusOr<v1::ListVersionsResponse> ListVersions(
      const std::string& scene);
  // map_version 0 unpins.
  absl::StatusOr<v1::PinVersionResponse> Pin(const std::string& scene,
                                             int64_t map_version);
  // Empty scene: every scene.
  absl::StatusOr<v1::RollbackResponse> Rollback(const std::string& scene);
  absl::StatusOr<v1::ReloadResponse> Reload();

  // grpc.health.v1: Check of `service` ("" = the whole server).
  absl::StatusOr<HealthStatus> HealthCheck(const std::string& service);
  // Watch of `service`: calls `on_status` for every status the server sends
  // until it returns false (then OK) or the stream ends (its status).
  // Blocks.
  absl::Status HealthWatch(const std::string& service,
                           const std::function<bool(HealthStatus)>& on_status);

 private:
  Client(ClientOptions options, std::shared_ptr<::grpc::Channel> channel);

  // Runs `rpc(context)` with the deadline (and the token if `admin`),
  // retrying on UNAVAILABLE with a fresh context each time.
  absl::Status Call(bool admin,
                    const std::function<::grpc::Status(::grpc::ClientContext*)>&
                        rpc) ABSL_LOCKS_EXCLUDED(mu_);
  double NextRandom() ABSL_LOCKS_EXCLUDED(mu_);

  const ClientOptions options_;
  const std::shared_ptr<::grpc::Channel> channel_;
  const std::unique_ptr<v1::PredictionService::Stub> prediction_;
  const std::unique_ptr<v1::SceneAdminService::Stub> admin_;
  const std::unique_ptr<::grpc::health::v1::Health::Stub> health_;
  absl::Mutex mu_;
  std::mt19937_64 rng_ ABSL_GUARDED_BY(mu_);
};

// GETs http://<http_address>/metrics (host:port, IPv4 or a name) over a
// plain socket and returns the body (Prometheus text). UNAVAILABLE when
// the connection fails, DEADLINE_EXCEEDED after `timeout`, INTERNAL for a
// non-200 answer (the message has the status line).
absl::StatusOr<std::string> FetchMetrics(const std::string& http_address,
                                         absl::Duration timeout = absl::Seconds(5));

}  // namespace dcm::client

#endif  // DCM_CLIENT_CLIENT_H_
