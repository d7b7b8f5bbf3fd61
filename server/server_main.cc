// dcm-server: parses flags, builds ServerOptions, runs dcm::server::Server
// until SIGTERM or SIGINT, then shuts down gracefully and exits 0.
#include <pthread.h>
#include <signal.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <set>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "absl/strings/str_split.h"
#include "common/allocator.h"
#include "common/file.h"
#include "common/shard.h"
#include "server/auth.h"
#include "server/idle_spin.h"
#include "server/server.h"

int main(int argc, char** argv) {
  const std::string allocator = dcm::TuneAllocatorForTensors();
  CLI::App app{"dcm-server: the Deep Context Maps prediction service (gRPC)"};
  dcm::server::ServerOptions o;
  std::string port_file, metrics_port_file, admin_token_file, scenes, shard, log_level = "info";
  double poll_interval_s = 5.0, drain_grace_s = 1.0, shutdown_timeout_s = 10.0,
         clean_staging_after_s = 600.0;
  int max_queue_delay_us = 0;
  bool no_batching = false, no_inotify = false, no_inline_compute = false,
       idle_spin = false;
  app.add_option("--store", o.store_root, "Checkpoint store root")->required();
  app.add_option("--address", o.address, "gRPC address (port 0 = pick one)")
      ->capture_default_str();
  app.add_option("--port-file", port_file, "Write the bound port here");
  app.add_option("--metrics-port-file", metrics_port_file,
                 "Write the bound /metrics port here (before --port-file)");
  app.add_option("--metrics-address", o.metrics_address,
                 "Prometheus /metrics address (empty = off)")
      ->capture_default_str();
  app.add_option("--keep-versions", o.manager.keep_versions,
                 "Good versions kept loaded per series")
      ->capture_default_str();
  app.add_option("--poll-interval", poll_interval_s,
                 "Seconds between full store scans (backstop to inotify; "
                 "<= 0 = off)")
      ->capture_default_str();
  app.add_flag("--no-inotify", no_inotify, "Poll only");
  app.add_option("--clean-staging-after", clean_staging_after_s,
                 "Each scan removes the store's unlocked staging entries (killed "
                 "writers' leftovers) this many seconds old (< 0 = never)")
      ->capture_default_str();
  app.add_option("--threads", o.manager.torch_threads, "LibTorch threads")
      ->capture_default_str();
  app.add_option("--batch-threads", o.batcher.threads,
                 "Threads computing batches")
      ->capture_default_str();
  app.add_option("--max-batch-agents", o.batcher.max_batch_agents,
                 "Agents per batch at most")
      ->capture_default_str();
  app.add_option("--max-queue-delay-us", max_queue_delay_us,
                 "Longest wait for a batch to fill, microseconds")
      ->capture_default_str();
  app.add_option("--max-queue", o.batcher.max_queue,
                 "Windows queued at most (then RESOURCE_EXHAUSTED)")
      ->capture_default_str();
  app.add_flag("--no-batching", no_batching, "One window per batch, no wait");
  app.add_flag("--no-inline-compute", no_inline_compute,
               "Hand every window to a batch thread, even when one is idle");
  app.add_flag("--idle-spin", idle_spin,
               "Keep every CPU of this process busy with a lowest-priority "
               "spinner (dedicated cores only: costs a whole CPU each)");
  app.add_option("--max-agents", o.limits.max_agents, "Agents per request")
      ->capture_default_str();
  app.add_option("--max-samples", o.limits.max_samples, "Samples per agent")
      ->capture_default_str();
  app.add_option("--max-candidates", o.limits.max_candidates,
                 "Samples per agent a request may ask to keep on walkable "
                 "ground from (PredictRequest.walkable_candidates)")
      ->capture_default_str();
  app.add_option("--max-upload-bytes", o.max_upload_bytes,
                 "Largest UploadScene payload (image + labels)")
      ->capture_default_str();
  app.add_option("--max-concurrent-uploads", o.max_concurrent_uploads,
                 "UploadScene calls at once (each encodes a map); one more "
                 "gets RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  app.add_flag("--fallback", o.fallback,
               "Answer unknown scenes with constant velocity (fallback=true)");
  auto* token_opt = app.add_option(
      "--admin-token", o.admin_token,
      "Bearer token for SceneAdminService (visible in ps: prefer "
      "--admin-token-file); none = admin calls unauthenticated");
  app.add_option("--admin-token-file", admin_token_file,
                 "File whose first line is the admin token")
      ->excludes(token_opt);
  app.add_flag("--insecure-admin", o.insecure_admin,
               "Allow SceneAdminService without a token on an address that "
               "is not loopback (refused otherwise)");
  app.add_option("--tls-cert", o.tls_cert_file, "Server certificate (PEM)");
  app.add_option("--tls-key", o.tls_key_file, "Server private key (PEM)");
  app.add_option("--tls-client-ca", o.tls_client_ca_file,
                 "CA for client certificates (enables mTLS)");
  app.add_option("--scenes", scenes, "Serve only these scenes (comma list)");
  app.add_option("--shard", shard, "Serve shard i of n of the scenes (i/n)");
  app.add_option("--drain-grace", drain_grace_s,
                 "Seconds health says NOT_SERVING before the port closes")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 86400.0));
  app.add_option("--shutdown-timeout", shutdown_timeout_s,
                 "Seconds in-flight calls may still take once the port is "
                 "closed (then they are cancelled)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 86400.0));
  app.add_option("--log-level", log_level,
                 "trace, debug, info, warn, error, off")
      ->capture_default_str();
  app.footer(
      "Endpoints: gRPC dcm.v1.PredictionService, dcm.v1.SceneAdminService, "
      "grpc.health.v1.Health (names \"\", \"dcm.v1.PredictionService\", "
      "\"scene/<name>\") and reflection on --address; Prometheus text at "
      "http://<--metrics-address>/metrics. SIGTERM/SIGINT: health NOT_SERVING, "
      "--drain-grace, close the port, finish in-flight calls, exit 0. "
      "Exits non-zero, with one line naming the problem, on bad flags or "
      "a failed start. See server/README.md.");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  auto fail = [](const std::string& message) {
    std::cerr << "dcm-server: " << message << "\n";
    return 2;
  };
  const spdlog::level::level_enum level = spdlog::level::from_str(log_level);
  if (level == spdlog::level::off && log_level != "off")
    return fail("--log-level: unknown level '" + log_level + "'");
  auto default_logger = spdlog::stderr_color_mt("dcm");
  default_logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ [%n] %v");
  spdlog::set_default_logger(default_logger);
  spdlog::set_level(level);

  if (!admin_token_file.empty()) {
    auto token = dcm::server::ReadTokenFile(admin_token_file);
    if (!token.ok()) return fail("--admin-token-file: " + std::string(token.status().message()));
    o.admin_token = *token;
  }
  o.manager.poll_interval = absl::Seconds(poll_interval_s);
  o.manager.use_inotify = !no_inotify;
  o.manager.clean_staging_after =
      clean_staging_after_s < 0 ? -absl::InfiniteDuration()
                                : absl::Seconds(clean_staging_after_s);
  o.batcher.max_queue_delay = absl::Microseconds(max_queue_delay_us);
  o.batcher.batching = !no_batching;
  o.batcher.compute_inline = !no_inline_compute;
  o.drain_grace = absl::Seconds(drain_grace_s);
  o.shutdown_timeout = absl::Seconds(shutdown_timeout_s);
  std::set<std::string> only;
  for (absl::string_view s : absl::StrSplit(scenes, ',', absl::SkipEmpty()))
    only.emplace(s);
  int shard_index = 0, shard_count = 1;
  if (!shard.empty()) {
    auto parsed = dcm::ParseShard(shard);
    if (!parsed.ok()) return fail("--shard: " + std::string(parsed.status().message()));
    std::tie(shard_index, shard_count) = *parsed;
  }
  if (!only.empty() || shard_count > 1) {
    o.manager.scene_filter = [only, shard_index,
                              shard_count](const std::string& scene) {
      if (!only.empty() && only.count(scene) == 0) return false;
      return dcm::InShard(scene, shard_index, shard_count);
    };
  }

  // SIGTERM / SIGINT are taken by sigwait below, in this thread only.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto server = dcm::server::Server::Create(o);
  if (!server.ok()) return fail(std::string(server.status().message()));
  const std::string address = (*server)->address();
  // The metrics port first: a caller that waits for --port-file finds both.
  if (!metrics_port_file.empty()) {
    const absl::Status written = dcm::WriteFileAtomically(
        metrics_port_file, std::to_string((*server)->metrics_port()) + "\n");
    if (!written.ok())
      return fail("--metrics-port-file: " + std::string(written.message()));
  }
  if (!port_file.empty()) {
    const absl::Status written = dcm::WriteFileAtomically(
        port_file, std::to_string((*server)->port()) + "\n");
    if (!written.ok()) return fail("--port-file: " + std::string(written.message()));
  }
  spdlog::get("server") ? spdlog::get("server")->info("listening on {} ({})", address, allocator)
                        : spdlog::info("listening on {} ({})", address, allocator);
  std::printf("listening on %s\n", address.c_str());
  if ((*server)->metrics_port() != 0)
    std::printf("metrics on %s:%d/metrics\n",
                o.metrics_address.substr(0, o.metrics_address.rfind(':')).c_str(),
                (*server)->metrics_port());
  std::fflush(stdout);

  std::unique_ptr<dcm::server::IdleSpinners> spinners;
  if (idle_spin) {
    auto started = dcm::server::IdleSpinners::Start();
    if (!started.ok()) return fail("--idle-spin: " + std::string(started.status().message()));
    spinners = *std::move(started);
    spdlog::info("idle spinners on {} CPUs", spinners->count());
  }

  int signal_number = 0;
  sigwait(&signals, &signal_number);
  spdlog::info("signal {}: shutting down", signal_number);
  spinners.reset();
  (*server)->Shutdown();
  return 0;
}
