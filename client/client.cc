#include "client/client.h"

#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/file.h"
#include "common/status.h"

namespace dcm::client {
namespace {

std::chrono::system_clock::time_point ToChrono(absl::Time t) {
  return absl::ToChronoTime(t);
}

// Names the call's scene in the x-dcm-scene header, which a router in front
// of scene shards matches (deploy/README.md "Scene-sharded serving"). A name
// that is not a legal header value is left out: the server rejects it anyway.
void AddSceneMetadata(::grpc::ClientContext* context, const std::string& scene) {
  if (scene.empty()) return;
  for (const char c : scene) {
    if (c < 0x20 || c > 0x7e) return;
  }
  context->AddMetadata("x-dcm-scene", scene);
}

absl::StatusOr<std::shared_ptr<::grpc::ChannelCredentials>> MakeCredentials(
    const TlsOptions& tls) {
  if (!tls.enabled && tls.root_ca_file.empty() && tls.cert_file.empty() &&
      tls.key_file.empty()) {
    return ::grpc::InsecureChannelCredentials();
  }
  if (tls.cert_file.empty() != tls.key_file.empty()) {
    return absl::InvalidArgumentError(
        "TLS: a client certificate needs its key and a key its certificate "
        "(--tls-cert and --tls-key)");
  }
  ::grpc::SslCredentialsOptions ssl;
  if (!tls.root_ca_file.empty()) {
    ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadFileToString(tls.root_ca_file));
  }
  if (!tls.cert_file.empty()) {
    ASSIGN_OR_RETURN(ssl.pem_cert_chain, ReadFileToString(tls.cert_file));
    ASSIGN_OR_RETURN(ssl.pem_private_key, ReadFileToString(tls.key_file));
  }
  return ::grpc::SslCredentials(ssl);
}

// Closes a file descriptor when it goes out of scope.
class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }

 private:
  const int fd_;
};

// Waits until `fd` is ready for `events` or `deadline` passes.
absl::Status WaitFd(int fd, short events, absl::Time deadline,
                    absl::string_view what) {
  for (;;) {
    const int64_t ms = absl::ToInt64Milliseconds(deadline - absl::Now());
    if (ms <= 0) {
      return absl::DeadlineExceededError(absl::StrCat(what, ": timed out"));
    }
    pollfd p{fd, events, 0};
    const int n = ::poll(&p, 1, static_cast<int>(std::min<int64_t>(ms, 1000)));
    if (n > 0) return absl::OkStatus();
    if (n < 0 && errno != EINTR) {
      return absl::UnavailableError(
          absl::StrCat(what, ": poll: ", std::strerror(errno)));
    }
  }
}

}  // namespace

absl::Status FromGrpcStatus(const ::grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                      status.error_message());
}

// ---------------------------------------------------------------------------
// PredictSession

PredictSession::~PredictSession() {
  if (!finished_) context_.TryCancel();
}

absl::StatusOr<v1::StreamPrediction> PredictSession::Step(
    const v1::StreamStep& step) {
  if (finished_) {
    return final_status_.ok()
               ? absl::FailedPreconditionError("the stream is finished")
               : final_status_;
  }
  v1::StreamPrediction prediction;
  if (stream_->Write(step) && stream_->Read(&prediction)) return prediction;
  // The stream ended: its status says why.
  final_status_ = FromGrpcStatus(stream_->Finish());
  finished_ = true;
  if (final_status_.ok()) {
    final_status_ =
        absl::InternalError("the server closed the stream without answering");
  }
  return final_status_;
}

absl::Status PredictSession::Finish() {
  if (finished_) return final_status_;
  finished_ = true;
  stream_->WritesDone();
  v1::StreamPrediction ignored;
  while (stream_->Read(&ignored)) {
  }
  final_status_ = FromGrpcStatus(stream_->Finish());
  return final_status_;
}

// ---------------------------------------------------------------------------
// Client

absl::StatusOr<std::unique_ptr<Client>> Client::Create(ClientOptions options) {
  if (options.address.empty()) {
    return absl::InvalidArgumentError("address: empty");
  }
  ASSIGN_OR_RETURN(auto credentials, MakeCredentials(options.tls));
  ::grpc::ChannelArguments args;
  if (!options.tls.server_name.empty()) {
    args.SetSslTargetNameOverride(options.tls.server_name);
  }
  // The client does its own retries (only on UNAVAILABLE); gRPC's built-in
  // transparent retries stay on, they never resend a request the server saw.
  auto channel =
      ::grpc::CreateCustomChannel(options.address, credentials, args);
  return std::unique_ptr<Client>(
      new Client(std::move(options), std::move(channel)));
}

Client::Client(ClientOptions options, std::shared_ptr<::grpc::Channel> channel)
    : options_(std::move(options)),
      channel_(std::move(channel)),
      prediction_(v1::PredictionService::NewStub(channel_)),
      admin_(v1::SceneAdminService::NewStub(channel_)),
      health_(::grpc::health::v1::Health::NewStub(channel_)),
      rng_(std::random_device{}()) {}

double Client::NextRandom() {
  absl::MutexLock lock(&mu_);
  return std::uniform_real_distribution<double>(0.0, 1.0)(rng_);
}

absl::Status Client::Call(
    bool admin,
    const std::function<::grpc::Status(::grpc::ClientContext*)>& rpc) {
  const absl::Time deadline = absl::Now() + options_.deadline;
  return RunWithRetries(
      options_.retry, deadline,
      [&]() {
        ::grpc::ClientContext context;
        context.set_deadline(ToChrono(deadline));
        if (admin && !options_.token.empty()) {
          context.AddMetadata("authorization",
                              absl::StrCat("Bearer ", options_.token));
        }
        return FromGrpcStatus(rpc(&context));
      },
      [](absl::Duration d) { absl::SleepFor(d); },
      [this]() { return NextRandom(); });
}

absl::StatusOr<v1::PredictResponse> Client::Predict(
    const v1::PredictRequest& request) {
  v1::PredictResponse response;
  RETURN_IF_ERROR(Call(false, [&](::grpc::ClientContext* context) {
    response.Clear();
    AddSceneMetadata(context, request.scene());
    return prediction_->Predict(context, request, &response);
  }));
  return response;
}

absl::StatusOr<std::unique_ptr<PredictSession>> Client::OpenPredictStream(
    const std::string& scene) {
  std::unique_ptr<PredictSession> session(new PredictSession());
  AddSceneMetadata(&session->context_, scene);
  session->stream_ = prediction_->PredictStream(&session->context_);
  if (session->stream_ == nullptr) {
    return absl::InternalError("PredictStream: no stream");
  }
  return session;
}

absl::StatusOr<v1::GetStatusResponse> Client::GetStatus() {
  v1::GetStatusResponse response;
  RETURN_IF_ERROR(Call(false, [&](::grpc::ClientContext* context) {
    response.Clear();
    return prediction_->GetStatus(context, v1::GetStatusRequest(), &response);
  }));
  return response;
}

absl::StatusOr<v1::UploadSceneResponse> Client::UploadScene(
    const SceneUploadFiles& files) {
  if (!files.labels_png_path.empty() && !files.polygons_json_path.empty()) {
    return absl::InvalidArgumentError(
        "labels: give a label PNG or polygons, not both");
  }
  v1::SceneHeader header;
  header.set_scene(files.scene);
  if (files.world_from_pixel.has_value()) {
    for (double v : *files.world_from_pixel) header.add_world_from_pixel(v);
  }
  header.set_scale(files.scale);
  ASSIGN_OR_RETURN(const std::string image, ReadFileToString(files.image_path));
  std::string labels;
  if (!files.labels_png_path.empty()) {
    ASSIGN_OR_RETURN(labels, ReadFileToString(files.labels_png_path));
    header.set_label_format(v1::SceneHeader::LABEL_FORMAT_PNG);
  } else if (!files.polygons_json_path.empty()) {
    ASSIGN_OR_RETURN(labels, ReadFileToString(files.polygons_json_path));
    header.set_label_format(v1::SceneHeader::LABEL_FORMAT_POLYGONS_JSON);
  }
  return UploadSceneBytes(header, image, labels);
}

absl::StatusOr<v1::UploadSceneResponse> Client::UploadSceneBytes(
    const v1::SceneHeader& header_in, const std::string& image_bytes,
    const std::string& label_bytes) {
  v1::SceneHeader header = header_in;
  header.set_image_bytes(static_cast<int64_t>(image_bytes.size()));
  header.set_labels_bytes(static_cast<int64_t>(label_bytes.size()));
  v1::UploadSceneResponse response;
  RETURN_IF_ERROR(Call(true, [&](::grpc::ClientContext* context) {
    response.Clear();
    AddSceneMetadata(context, header.scene());
    auto writer = admin_->UploadScene(context, &response);
    v1::UploadSceneChunk chunk;
    *chunk.mutable_header() = header;
    bool ok = writer->Write(chunk);
    for (size_t at = 0; ok && at < image_bytes.size(); at += kUploadChunkBytes) {
      chunk.set_image(image_bytes.substr(at, kUploadChunkBytes));
      ok = writer->Write(chunk);
    }
    for (size_t at = 0; ok && at < label_bytes.size(); at += kUploadChunkBytes) {
      chunk.set_labels(label_bytes.substr(at, kUploadChunkBytes));
      ok = writer->Write(chunk);
    }
    // A failed Write means the server ended the call: Finish says why.
    if (ok) writer->WritesDone();
    return writer->Finish();
  }));
  return response;
}

absl::StatusOr<v1::ListScenesResponse> Client::ListScenes() {
  v1::ListScenesResponse response;
  RETURN_IF_ERROR(Call(true, [&](::grpc::ClientContext* context) {
    response.Clear();
    return admin_->ListScenes(context, v1::ListScenesRequest(), &response);
  }));
  return response;
}

absl::StatusOr<v1::ListVersionsResponse> Client::ListVersions(
    const std::string& scene) {
  v1::ListVersionsRequest request;
  request.set_scene(scene);
  v1::ListVersionsResponse response;
  RETURN_IF_ERROR(Call(true, [&](::grpc::ClientContext* context) {
    response.Clear();
    return admin_->ListVersions(context, request, &response);
  }));
  return response;
}

absl::StatusOr<v1::PinVersionResponse> Client::Pin(const std::string& scene,
                                                   int64_t map_version) {
  v1::PinVersionRequest request;
  request.set_scene(scene);
  request.set_map_version(map_version);
  v1::PinVersionResponse response;
  RETURN_IF_ERROR(Call(true, [&](::grpc::ClientContext* context) {
    response.Clear();
    return admin_->PinVersion(context, request, &response);
  }));
  return response;
}

absl::StatusOr<v1::RollbackResponse> Client::Rollback(
    const std::string& scene) {
  v1::RollbackRequest request;
  request.set_scene(scene);
  v1::RollbackResponse response;
  RETURN_IF_ERROR(Call(true, [&](::grpc::ClientContext* context) {
    response.Clear();
    return admin_->Rollback(context, request, &response);
  }));
  return response;
}

absl::StatusOr<v1::ReloadResponse> Client::Reload() {
  v1::ReloadResponse response;
  RETURN_IF_ERROR(Call(true, [&](::grpc::ClientContext* context) {
    response.Clear();
    return admin_->Reload(context, v1::ReloadRequest(), &response);
  }));
  return response;
}

absl::StatusOr<HealthStatus> Client::HealthCheck(const std::string& service) {
  ::grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  ::grpc::health::v1::HealthCheckResponse response;
  RETURN_IF_ERROR(Call(false, [&](::grpc::ClientContext* context) {
    response.Clear();
    return health_->Check(context, request, &response);
  }));
  return response.status();
}

absl::Status Client::HealthWatch(
    const std::string& service,
    const std::function<bool(HealthStatus)>& on_status) {
  ::grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  ::grpc::ClientContext context;
  auto reader = health_->Watch(&context, request);
  ::grpc::health::v1::HealthCheckResponse response;
  while (reader->Read(&response)) {
    if (!on_status(response.status())) {
      context.TryCancel();
      reader->Finish();
      return absl::OkStatus();
    }
  }
  return FromGrpcStatus(reader->Finish());
}

// ---------------------------------------------------------------------------
// FetchMetrics

absl::StatusOr<std::string> FetchMetrics(const std::string& http_address,
                                         absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  const size_t colon = http_address.rfind(':');
  if (colon == std::string::npos || colon == 0 ||
      colon + 1 == http_address.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "metrics address '", http_address, "': expected host:port"));
  }
  std::string host = http_address.substr(0, colon);
  const std::string port = http_address.substr(colon + 1);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (const int rc = ::getaddrinfo(host.c_str(), port.c_str(), &hints, &found);
      rc != 0) {
    return absl::UnavailableError(absl::StrCat(
        "metrics address '", http_address, "': ", ::gai_strerror(rc)));
  }
  std::unique_ptr<addrinfo, decltype(&::freeaddrinfo)> addresses(
      found, &::freeaddrinfo);
  Fd fd(::socket(found->ai_family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC,
                 0));
  if (fd.get() < 0) {
    return absl::InternalError(absl::StrCat("socket: ", std::strerror(errno)));
  }
  if (::connect(fd.get(), found->ai_addr, found->ai_addrlen) != 0) {
    if (errno != EINPROGRESS) {
      return absl::UnavailableError(absl::StrCat(
          "connect ", http_address, ": ", std::strerror(errno)));
    }
    RETURN_IF_ERROR(WaitFd(fd.get(), POLLOUT, deadline,
                           absl::StrCat("connect ", http_address)));
    int error = 0;
    socklen_t len = sizeof(error);
    ::getsockopt(fd.get(), SOL_SOCKET, SO_ERROR, &error, &len);
    if (error != 0) {
      return absl::UnavailableError(absl::StrCat(
          "connect ", http_address, ": ", std::strerror(error)));
    }
  }
  const std::string request =
      absl::StrCat("GET /metrics HTTP/1.0\r\nHost: ", http_address,
                   "\r\nAccept: text/plain\r\nConnection: close\r\n\r\n");
  for (size_t sent = 0; sent < request.size();) {
    RETURN_IF_ERROR(WaitFd(fd.get(), POLLOUT, deadline, "send /metrics"));
    const ssize_t n = ::send(fd.get(), request.data() + sent,
                             request.size() - sent, MSG_NOSIGNAL);
    if (n < 0 && errno != EAGAIN && errno != EINTR) {
      return absl::UnavailableError(
          absl::StrCat("send /metrics: ", std::strerror(errno)));
    }
    if (n > 0) sent += static_cast<size_t>(n);
  }
  std::string reply;
  char buffer[16384];
  for (;;) {
    RETURN_IF_ERROR(WaitFd(fd.get(), POLLIN, deadline, "read /metrics"));
    const ssize_t n = ::recv(fd.get(), buffer, sizeof(buffer), 0);
    if (n == 0) break;
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) continue;
      return absl::UnavailableError(
          absl::StrCat("read /metrics: ", std::strerror(errno)));
    }
    reply.append(buffer, static_cast<size_t>(n));
  }
  const size_t line_end = reply.find("\r\n");
  const std::string status_line = reply.substr(0, line_end);
  // "HTTP/1.x 200 OK"
  const size_t space = status_line.find(' ');
  int code = 0;
  if (space == std::string::npos ||
      !absl::SimpleAtoi(status_line.substr(space + 1, 3), &code)) {
    return absl::InternalError(absl::StrCat(
        "GET http://", http_address, "/metrics: not an HTTP answer"));
  }
  if (code != 200) {
    return absl::InternalError(absl::StrCat("GET http://", http_address,
                                            "/metrics: ", status_line));
  }
  const size_t body = reply.find("\r\n\r\n");
  if (body == std::string::npos) return std::string();
  if (absl::StrContains(absl::AsciiStrToLower(reply.substr(0, body)),
                        "transfer-encoding: chunked")) {
    // HTTP/1.0 requests are never answered chunked by a conforming server,
    // but decode it anyway.
    std::string decoded;
    size_t at = body + 4;
    while (at < reply.size()) {
      const size_t eol = reply.find("\r\n", at);
      if (eol == std::string::npos) break;
      size_t size = 0;
      if (!absl::SimpleHexAtoi(reply.substr(at, eol - at), &size) ||
          size == 0) {
        break;
      }
      decoded.append(reply, eol + 2, size);
      at = eol + 2 + size + 2;
    }
    return decoded;
  }
  return reply.substr(body + 4);
}

}  // namespace dcm::client
