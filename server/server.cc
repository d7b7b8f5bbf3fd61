#include "server/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/file.h"
#include "common/status.h"
#include "server/admin_service.h"
#include "server/auth.h"
#include "server/health_service.h"
#include "server/logging.h"
#include "server/metrics.h"
#include "server/metrics_http.h"
#include "server/prediction_service.h"
#include "server/service_context.h"
#include "serving/engine.h"

namespace dcm::server {
namespace {

constexpr char kPredictionServiceName[] = "dcm.v1.PredictionService";

std::string HostOf(const std::string& address) {
  const size_t colon = address.rfind(':');
  return colon == std::string::npos ? address : address.substr(0, colon);
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials(
    const ServerOptions& options) {
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError(
        "tls: give both --tls-cert and --tls-key, or neither");
  }
  if (options.tls_cert_file.empty()) {
    if (!options.tls_client_ca_file.empty())
      return absl::InvalidArgumentError(
          "tls: --tls-client-ca needs --tls-cert and --tls-key");
    return grpc::InsecureServerCredentials();
  }
  grpc::SslServerCredentialsOptions ssl;
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  ASSIGN_OR_RETURN(pair.private_key, ReadFileToString(options.tls_key_file));
  ASSIGN_OR_RETURN(pair.cert_chain, ReadFileToString(options.tls_cert_file));
  ssl.pem_key_cert_pairs.push_back(std::move(pair));
  if (!options.tls_client_ca_file.empty()) {
    ASSIGN_OR_RETURN(ssl.pem_root_certs,
                     ReadFileToString(options.tls_client_ca_file));
    ssl.client_certificate_request =
        GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(ssl);
}

// Forwards the manager's events to metrics, logs and per-scene health.
class Listener final : public serving::ManagerListener {
 public:
  Listener(Metrics* metrics, ServiceContext* context)
      : metrics_(metrics), context_(context), log_(Logger("manager")) {}

  void set_health(HealthService* health) { health_ = health; }

  void OnReload(const serving::ReloadEvent& e) override {
    metrics_->ObserveReload(e.series, e.ok, e.reason, e.seconds);
    if (e.ok) {
      log_->info("loaded {}/{} in {:.3f} s", e.series, e.version, e.seconds);
    } else {
      log_->warn("refused {}/{} ({}): {}", e.series, e.version, e.reason,
                 e.error);
    }
  }

  void OnSceneState(const std::string& scene, bool serving) override {
    log_->info("scene {} {}", scene, serving ? "SERVING" : "NOT_SERVING");
    // After Drain() the health service ignores this (stays NOT_SERVING).
    if (health_ != nullptr) health_->SetServing("scene/" + scene, serving);
  }

 private:
  Metrics* const metrics_;
  ServiceContext* const context_;
  const std::shared_ptr<spdlog::logger> log_;
  HealthService* health_ = nullptr;
};

}  // namespace

class Server::Impl {
 public:
  ServerOptions options;
  std::shared_ptr<spdlog::logger> log = Logger("server");
  std::unique_ptr<Metrics> metrics;
  std::unique_ptr<serving::ModelManager> manager;
  std::unique_ptr<Batcher> batcher;
  ServiceContext context;
  std::unique_ptr<Listener> listener;
  std::unique_ptr<PredictionServiceImpl> prediction;
  std::unique_ptr<AdminServiceImpl> admin;
  // Declared before grpc_server: destroyed after it (its Watch reactors
  // must be done).
  std::unique_ptr<HealthService> health;
  std::unique_ptr<grpc::Server> grpc_server;
  std::unique_ptr<MetricsHttpServer> exposer;
  bool shut_down = false;
};

absl::StatusOr<std::unique_ptr<Server>> Server::Create(ServerOptions options) {
  if (options.store_root.empty())
    return absl::InvalidArgumentError("store: required");
  if (options.max_upload_bytes < 1)
    return absl::InvalidArgumentError("max_upload_bytes: must be >= 1");
  if (options.max_concurrent_uploads < 1)
    return absl::InvalidArgumentError(
        "--max-concurrent-uploads: must be >= 1");
  if (options.limits.max_agents < 1 || options.limits.max_samples < 1)
    return absl::InvalidArgumentError(
        "max_agents and max_samples: must be >= 1");
  if (options.limits.max_candidates < 0)
    return absl::InvalidArgumentError("max_candidates: must be >= 0");
  if (options.admin_token.empty() && !options.insecure_admin &&
      !IsLoopbackAddress(options.address)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "--address ", options.address,
        " is not loopback and no admin token is set: anyone reaching it could "
        "upload, pin, roll back and reload; give --admin-token-file (or "
        "--insecure-admin to accept that)"));
  }
  auto impl = std::make_unique<Impl>();
  Impl& s = *impl;
  s.options = options;
  s.metrics = std::make_unique<Metrics>();

  serving::ManagerOptions manager_options = options.manager;
  manager_options.store_root = options.store_root;
  ASSIGN_OR_RETURN(s.manager,
                   serving::ModelManager::Create(std::move(manager_options)));

  Batcher::Options batcher_options = options.batcher;
  Metrics* const metrics = s.metrics.get();
  batcher_options.on_batch = [metrics](int, int agents) {
    metrics->ObserveBatch(agents);
  };
  batcher_options.on_expired = [metrics](int windows) {
    metrics->ObserveExpired(windows);
  };
  ASSIGN_OR_RETURN(
      s.batcher,
      Batcher::Create(batcher_options,
                      [](absl::Span<const serving::WindowInput* const> w,
                         serving::PredictTiming* timing) {
                        return serving::PredictWindows(w, timing);
                      }));

  s.context.manager = s.manager.get();
  s.context.batcher = s.batcher.get();
  s.context.metrics = s.metrics.get();
  s.context.limits = options.limits;
  s.context.fallback = options.fallback;
  s.context.max_upload_bytes = options.max_upload_bytes;
  s.context.max_concurrent_uploads = options.max_concurrent_uploads;
  s.context.upload_commit_hook_for_testing =
      options.upload_commit_hook_for_testing;
  s.context.auth = TokenAuth(options.admin_token);
  s.context.store_root = options.store_root;
  s.listener = std::make_unique<Listener>(s.metrics.get(), &s.context);
  s.prediction = std::make_unique<PredictionServiceImpl>(&s.context);
  s.admin = std::make_unique<AdminServiceImpl>(&s.context);
  s.health = std::make_unique<HealthService>();
  HealthService* const health = s.health.get();
  health->SetServing("", false);
  health->SetServing(kPredictionServiceName, false);

  ASSIGN_OR_RETURN(std::shared_ptr<grpc::ServerCredentials> credentials,
                   Credentials(options));
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  // Our grpc.health.v1 (health_service.h) instead of grpc++'s built-in one.
  DisableDefaultHealthService(&builder);
  int port = 0;
  builder.AddListeningPort(options.address, credentials, &port);
  builder.RegisterService(s.prediction.get());
  builder.RegisterService(s.admin.get());
  builder.RegisterService(health);
  s.grpc_server = builder.BuildAndStart();
  if (s.grpc_server == nullptr || port == 0) {
    return absl::UnavailableError(
        absl::StrCat("address: cannot listen on ", options.address));
  }
  s.listener->set_health(health);
  s.manager->SetListener(s.listener.get());

  s.metrics->SetRefresher([manager = s.manager.get(),
                           batcher = s.batcher.get()](Metrics& m) {
    const serving::ManagerStatus status = manager->GetStatus();
    int serving = 0;
    std::set<StageKey> loaded;
    for (const serving::SceneState& scene : status.scenes) {
      if (scene.state == serving::SceneLoadState::kServing) ++serving;
      for (const serving::VersionState& v : scene.map_versions) {
        if (v.loaded) loaded.insert({scene.scene, v.weights_version, v.version});
      }
    }
    m.SetScenesServing(serving);
    m.SetLoadedTensorBytes(status.loaded_bytes);
    m.SetQueueDepth(batcher->QueueDepth());
    m.Prune(loaded);
  });

  std::unique_ptr<Server> server(new Server(std::move(impl)));
  server->port_ = port;
  if (!options.metrics_address.empty()) {
    ASSIGN_OR_RETURN(
        server->impl_->exposer,
        MetricsHttpServer::Start(options.metrics_address,
                                 [metrics = server->impl_->metrics.get()] {
                                   return metrics->SerializeText();
                                 }));
    server->metrics_port_ = server->impl_->exposer->port();
  }

  // The first scan: health turns SERVING when it is done.
  absl::StatusOr<serving::ReloadReport> report = server->impl_->manager->Start();
  if (!report.ok()) return report.status();
  int loaded = 0, failed = 0;
  for (const serving::ReloadEvent& e : report->events) (e.ok ? loaded : failed)++;
  for (const serving::SceneState& scene :
       server->impl_->manager->GetStatus().scenes) {
    const bool serving = scene.state == serving::SceneLoadState::kServing;
    health->SetServing("scene/" + scene.scene, serving);
    if (serving) {
      auto servable = server->impl_->manager->Acquire(scene.scene);
      if (servable.ok()) {
        server->impl_->context.obs_len.store((*servable)->obs_len);
        server->impl_->context.pred_len.store((*servable)->pred_len);
      }
    }
  }
  server->impl_->context.ready.store(true);
  health->SetServing("", true);
  health->SetServing(kPredictionServiceName, true);
  if (options.admin_token.empty() && !IsLoopbackAddress(options.address)) {
    server->impl_->log->warn(
        "admin calls (upload, pin, rollback, reload) are unauthenticated on "
        "{} (--insecure-admin): set --admin-token-file",
        options.address);
  }
  server->impl_->log->info(
      "serving store {} on {} (metrics port {}): first scan loaded {}, "
      "refused {}",
      options.store_root, server->address(), server->metrics_port_, loaded,
      failed);
  return server;
}

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Server::~Server() { Shutdown(); }

std::string Server::address() const {
  return absl::StrCat(HostOf(impl_->options.address), ":", port_);
}

void Server::Shutdown() {
  absl::MutexLock lock(&mu_);
  Impl& s = *impl_;
  if (s.shut_down) return;
  s.shut_down = true;
  if (s.grpc_server != nullptr) {
    s.log->info("draining: health NOT_SERVING, closing the port in {}",
                absl::FormatDuration(s.options.drain_grace));
    s.context.draining.store(true);
    // Every health name NOT_SERVING, delivered to open Watch streams, which
    // stay open while the port does.
    s.health->Drain();
    absl::SleepFor(s.options.drain_grace);
    // Ends the Watch streams (UNAVAILABLE, after their NOT_SERVING) so that
    // only in-flight predictions hold grpc::Server::Shutdown.
    s.health->Shutdown();
    const absl::Time closing = absl::Now();
    s.grpc_server->Shutdown(std::chrono::system_clock::now() +
                            absl::ToChronoSeconds(s.options.shutdown_timeout));
    s.grpc_server->Wait();
    s.log->debug("port closed, in-flight calls done in {}",
                 absl::FormatDuration(absl::Now() - closing));
  }
  const absl::Time stopping = absl::Now();
  if (s.batcher != nullptr) s.batcher->Shutdown();
  if (s.manager != nullptr) s.manager->Stop();
  s.exposer.reset();
  s.log->info("shut down (batcher, store watcher, metrics stopped in {})",
              absl::FormatDuration(absl::Now() - stopping));
}

}  // namespace dcm::server
