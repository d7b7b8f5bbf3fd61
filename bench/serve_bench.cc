#include "bench/serve_bench.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "bench/cpu_affinity.h"
#include "bench/load_generator.h"
#include "bench/serve_common.h"
#include "bench/serve_load.h"
#include "bench/publish_random.h"
#include "bench/server_process.h"
#include "client/client.h"
#include "common/file.h"
#include "common/status.h"
#include "predictor/model_config.h"
#include "trainer/publish.h"

namespace dcm::bench {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Publishes the model in model_dir again every publish_every_s seconds while
// under load; measures publish-to-first-response and p99 during reloads.
absl::Status RunReloadPhase(const ServeBenchOptions& o,
                            const std::string& model_dir,
                            const std::string& store,
                            const std::string& address,
                            const std::string& metrics_address,
                            Report& report) {
  ASSIGN_OR_RETURN(auto c, ClientFor(address));
  ASSIGN_OR_RETURN(const v1::GetStatusResponse status, c->GetStatus());
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  LoadSpec spec;
  spec.rate = o.reload_rate;
  spec.duration_s = o.reload_duration_s;
  spec.requests = MakeRequests(o.scene, o.reload_agents, status.obs_len(),
                               o.height, o.width, o.samples, 64, 99);
  {  // Warm-up.
    LoadSpec warm = spec;
    warm.duration_s = o.warmup_s;
    RunOpenLoop(channel, warm);
  }
  struct Publish {
    Clock::time_point start, end;
    int64_t map_version = 0;
    int64_t weights_version = 0;
    std::string error;
  };
  std::vector<Publish> publishes;
  std::atomic<bool> stop{false};
  const Clock::time_point begin = Clock::now();
  std::thread publisher([&] {
    for (int k = 0;; ++k) {
      const Clock::time_point at =
          begin + std::chrono::duration_cast<Clock::duration>(
                      std::chrono::duration<double>(2.0 + k * o.publish_every_s));
      if (std::chrono::duration<double>(at - begin).count() >
          o.reload_duration_s - 2.0) {
        return;
      }
      while (Clock::now() < at) {
        if (stop.load()) return;
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
      Publish p;
      p.start = Clock::now();
      auto published = trainer::PublishModel(model_dir, store,
                                             {{"note", "dcm-bench reload"}});
      p.end = Clock::now();
      if (published.ok()) {
        p.weights_version = published->weights;
        p.map_version = published->maps.count(o.scene) ? published->maps.at(o.scene) : 0;
      } else {
        p.error = published.status().ToString();
      }
      publishes.push_back(p);
    }
  });
  const ServerCounters before = Scrape(metrics_address);
  LoadResult r = RunOpenLoop(channel, spec);
  stop.store(true);
  publisher.join();
  const nlohmann::json stages = StageMeans(before, Scrape(metrics_address));
  const auto rel = [&](Clock::time_point t) {
    return std::chrono::duration<double>(t - r.t0).count();
  };
  // Reload windows: from the publish start to 0.5 s after the first
  // response that used the new map version.
  std::vector<std::pair<double, double>> windows;
  std::vector<double> publish_to_serve, publish_seconds;
  nlohmann::json publish_json = nlohmann::json::array();
  for (const Publish& p : publishes) {
    double first = -1;
    for (const Completion& cmp : r.completions) {
      if (cmp.code == 0 && cmp.map_version >= p.map_version &&
          p.map_version > 0) {
        first = cmp.completed_s;
        break;
      }
    }
    const double end_s = rel(p.end), start_s = rel(p.start);
    publish_seconds.push_back(end_s - start_s);
    if (first >= 0) publish_to_serve.push_back(first - end_s);
    windows.push_back({start_s, first >= 0 ? first + 0.5 : r.elapsed_s});
    publish_json.push_back({{"map_version", p.map_version},
                            {"weights_version", p.weights_version},
                            {"publish_s", end_s - start_s},
                            {"publish_to_first_response_s",
                             first >= 0 ? first - end_s : -1.0},
                            {"error", p.error}});
  }
  LatencyHistogram steady, during;
  int64_t lost = 0;
  for (const Completion& cmp : r.completions) {
    if (cmp.code != 0) {
      ++lost;
      continue;
    }
    bool in_window = false;
    for (const auto& [a, b] : windows) in_window |= cmp.scheduled_s >= a && cmp.scheduled_s <= b;
    const uint64_t ns = static_cast<uint64_t>((cmp.completed_s - cmp.scheduled_s) * 1e9);
    (in_window ? during : steady).Record(ns);
  }
  std::sort(publish_to_serve.begin(), publish_to_serve.end());
  const double p2s_median =
      publish_to_serve.empty() ? -1 : publish_to_serve[publish_to_serve.size() / 2];
  const double p2s_max = publish_to_serve.empty() ? -1 : publish_to_serve.back();
  double publish_median = 0;
  if (!publish_seconds.empty()) {
    std::sort(publish_seconds.begin(), publish_seconds.end());
    publish_median = publish_seconds[publish_seconds.size() / 2];
  }
  const double ratio = steady.count() && during.count()
                           ? static_cast<double>(during.Quantile(0.99)) /
                                 static_cast<double>(steady.Quantile(0.99))
                           : 0;
  absl::StrAppend(
      &report.reload_rows,
      absl::StrFormat("| %d x %d agents/s | %zu | %.2f | %.3f / %.3f | %.3f "
                      "/ %.3f | %.3f / %.3f | %.2fx | %lld (%s) |\n",
                      static_cast<int>(o.reload_rate), o.reload_agents,
                      publishes.size(), publish_median, p2s_median, p2s_max,
                      Ms(steady.Quantile(0.5)), Ms(steady.Quantile(0.99)),
                      Ms(during.Quantile(0.5)), Ms(during.Quantile(0.99)),
                      ratio, static_cast<long long>(lost), CodesCell(r.codes)));
  report.json["reload"].push_back({{"rate_rps", o.reload_rate},
                                   {"agents", o.reload_agents},
                                   {"duration_s", o.reload_duration_s},
                                   {"publish_every_s", o.publish_every_s},
                                   {"publishes", publish_json},
                                   {"publish_to_first_response_median_s", p2s_median},
                                   {"publish_to_first_response_max_s", p2s_max},
                                   {"steady", LatencyJson(steady)},
                                   {"during_reload", LatencyJson(during)},
                                   {"p99_ratio", ratio},
                                   {"non_ok", lost},
                                   {"codes", r.codes},
                                   {"server_stages", stages}});
  std::fprintf(stderr,
               "reload: %zu publishes, publish-to-serve median %.3f s max %.3f "
               "s, p99 steady %.3f ms during %.3f ms (%.2fx), non-OK %lld\n",
               publishes.size(), p2s_median, p2s_max, Ms(steady.Quantile(0.99)),
               Ms(during.Quantile(0.99)), ratio, static_cast<long long>(lost));
  return absl::OkStatus();
}

// Starts a server on `store`, sends a few predictions to `scenes`, returns
// {rss bytes, GetStatus.resident_bytes, startup seconds}.
absl::StatusOr<nlohmann::json> MeasureMemory(const ServeBenchOptions& o,
                                             const std::string& bin,
                                             const std::string& store,
                                             const std::vector<std::string>& scenes,
                                             const std::vector<std::string>& extra,
                                             const std::string& log_prefix) {
  ASSIGN_OR_RETURN(auto server,
                   StartServer(bin, store, extra, log_prefix, 900));
  ASSIGN_OR_RETURN(auto c, ClientFor(server->address()));
  ASSIGN_OR_RETURN(v1::GetStatusResponse status, c->GetStatus());
  int serving = 0;
  for (const auto& s : status.scenes()) serving += s.state() == v1::LOAD_STATE_SERVING;
  for (size_t i = 0; i < std::min<size_t>(scenes.size(), 3); ++i) {
    for (const v1::PredictRequest& r :
         MakeRequests(scenes[i], 10, status.obs_len(), o.height, o.width, 1, 5, i)) {
      ASSIGN_OR_RETURN(auto response, c->Predict(r));
      (void)response;
    }
  }
  ASSIGN_OR_RETURN(status, c->GetStatus());
  const int64_t rss = server->RssBytes();
  return nlohmann::json{{"scenes", scenes.size()},
                        {"scenes_serving", serving},
                        {"rss_bytes", rss},
                        {"status_resident_bytes", status.resident_bytes()},
                        {"startup_s", server->startup_seconds()}};
}

std::vector<std::string> SplitArgs(const std::string& s) {
  return absl::StrSplit(s, ' ', absl::SkipEmpty());
}

std::string MachineLine() {
  std::ifstream cpu("/proc/cpuinfo");
  std::string line, model = "?";
  while (std::getline(cpu, line)) {
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  }
  return absl::StrCat(std::thread::hardware_concurrency(), " cores (", model, ")");
}

}  // namespace

absl::Status RunServeBench(const ServeBenchOptions& o) {
  Report report;
  const bool own_servers = o.address.empty();
  std::string work = o.work_dir;
  bool remove_work = false;
  if (own_servers && work.empty()) {
    std::string tmpl = (fs::temp_directory_path() / "dcm_serve_bench_XXXXXX").string();
    if (mkdtemp(tmpl.data()) == nullptr) {
      return absl::InternalError("mkdtemp failed");
    }
    work = tmpl;
    remove_work = true;
  }
  const std::string bin = ServerBinary(o);
  const predictor::ModelConfig config = ConfigNamed(o.config);
  const std::string model_dir = work + "/model";
  const auto t_begin = Clock::now();
  nlohmann::json model_info;
  if (own_servers) {
    if (!fs::exists(bin)) {
      return absl::NotFoundError(absl::StrCat(bin, ": no dcm-server binary (--server-bin)"));
    }
    RandomModelOptions ro;
    ro.store_root = work + "/store-seed";
    ro.config = config;
    ro.scenes = {SceneOf(o.scene, o.height, o.width)};
    ro.model_dir = model_dir;
    const auto t0 = Clock::now();
    ASSIGN_OR_RETURN(auto published, PublishRandomModel(ro));
    (void)published;
    int64_t weight_bytes = 0;
    for (const char* f : {"generator.pt", "discriminator.pt", "map_auxiliary.pt"}) {
      std::error_code ec;
      const auto n = fs::file_size(model_dir + "/" + f, ec);
      if (!ec) weight_bytes += static_cast<int64_t>(n);
    }
    std::error_code ec;
    model_info = {{"config", o.config},
                  {"scene", {{"height", o.height}, {"width", o.width}}},
                  {"weights_file_bytes", weight_bytes},
                  {"map_file_bytes",
                   static_cast<int64_t>(fs::file_size(model_dir + "/maps/0/map.pt", ec))},
                  {"build_and_publish_s",
                   std::chrono::duration<double>(Clock::now() - t0).count()}};
  }

  ASSIGN_OR_RETURN(const std::vector<int> all_cpus, ParseCpuList(""));
  ASSIGN_OR_RETURN(const std::vector<int> server_cpus, ParseCpuList(o.server_cpus));
  ASSIGN_OR_RETURN(const std::vector<int> client_cpus, ParseCpuList(o.client_cpus));
  for (const std::string& placement : o.placements) {
    if (placement != "pinned" && placement != "shared")
      return absl::InvalidArgumentError("--placements: pinned or shared");
  }
  // Places this process and `server_pid` (0 = none) for `placement`.
  const auto place = [&](const std::string& placement,
                         pid_t server_pid) -> absl::Status {
    const bool pinned = placement == "pinned";
    RETURN_IF_ERROR(PinProcess(0, pinned ? client_cpus : all_cpus));
    if (server_pid > 0)
      RETURN_IF_ERROR(PinProcess(server_pid, pinned ? server_cpus : all_cpus));
    return absl::OkStatus();
  };
  if (!own_servers) {
    for (const std::string& placement : o.placements) {
      RETURN_IF_ERROR(place(placement, 0));
      RETURN_IF_ERROR(RunLoadPhases(o, "external", placement, o.address, "", report));
    }
    RETURN_IF_ERROR(PinProcess(0, all_cpus));
  } else {
    for (const std::string& mode : o.batching) {
      if (mode != "on" && mode != "off") {
        return absl::InvalidArgumentError("--batching: on or off");
      }
      const std::string store = work + "/store-" + mode;
      RETURN_IF_ERROR(trainer::PublishModel(model_dir, store, {}).status());
      std::vector<std::string> extra = SplitArgs(o.server_args);
      if (mode == "off") extra.push_back("--no-batching");
      ASSIGN_OR_RETURN(auto server, StartServer(bin, store, extra,
                                                work + "/server-" + mode, 300));
      {
        ASSIGN_OR_RETURN(auto c, ClientFor(server->address()));
        RETURN_IF_ERROR(WaitSceneServing(*c, o.scene, 60));
      }
      std::fprintf(stderr, "server (batching %s) on %s, metrics %s\n",
                   mode.c_str(), server->address().c_str(),
                   server->metrics_address().c_str());
      for (const std::string& placement : o.placements) {
        RETURN_IF_ERROR(place(placement, server->pid()));
        RETURN_IF_ERROR(RunLoadPhases(o, mode, placement, server->address(),
                                      server->metrics_address(), report));
      }
      RETURN_IF_ERROR(place("shared", server->pid()));
      if (mode == "on" && o.publish_every_s > 0) {
        RETURN_IF_ERROR(RunReloadPhase(o, model_dir, store, server->address(),
                                       server->metrics_address(), report));
      }
      server->Stop();
    }
    if (o.memory_scenes > 0) {
      const std::vector<std::string> extra = SplitArgs(o.server_args);
      const std::string store1 = work + "/store-mem1";
      RETURN_IF_ERROR(trainer::PublishModel(model_dir, store1, {}).status());
      ASSIGN_OR_RETURN(nlohmann::json one,
                       MeasureMemory(o, bin, store1, {o.scene}, extra,
                                     work + "/server-mem1"));
      RandomModelOptions ro;
      ro.store_root = work + "/store-mem" + std::to_string(o.memory_scenes);
      ro.config = config;
      std::vector<std::string> names;
      for (int i = 0; i < o.memory_scenes; ++i) {
        names.push_back(absl::StrFormat("s%03d", i));
        ro.scenes.push_back(SceneOf(names.back(), o.height, o.width));
      }
      ro.model_dir = work + "/model-mem";
      RETURN_IF_ERROR(PublishRandomModel(ro).status());
      fs::remove_all(ro.model_dir);
      ASSIGN_OR_RETURN(nlohmann::json many,
                       MeasureMemory(o, bin, ro.store_root, names, extra,
                                     work + "/server-mem-many"));
      const double per_scene =
          (many["rss_bytes"].get<double>() - one["rss_bytes"].get<double>()) /
          (o.memory_scenes - 1);
      const double map_bytes = 2.0 * o.height * o.width * 4;
      report.json["memory"] = {{"one_scene", one},
                               {"many_scenes", many},
                               {"rss_per_extra_scene_bytes", per_scene},
                               {"map_tensor_bytes", map_bytes}};
      for (const nlohmann::json* m : {&one, &many}) {
        absl::StrAppend(
            &report.memory_rows,
            absl::StrFormat("| %d | %d | %.1f | %.1f | %.1f |\n",
                            (*m)["scenes"].get<int>(),
                            (*m)["scenes_serving"].get<int>(),
                            (*m)["rss_bytes"].get<double>() / 1048576.0,
                            (*m)["status_resident_bytes"].get<double>() / 1048576.0,
                            (*m)["startup_s"].get<double>()));
      }
      absl::StrAppend(&report.memory_rows,
                      absl::StrFormat("\nPer extra scene: %.2f MiB of RSS (the "
                                      "map tensor itself is %.2f MiB).\n",
                                      per_scene / 1048576.0, map_bytes / 1048576.0));
      std::fprintf(stderr, "memory: 1 scene %.1f MiB, %d scenes %.1f MiB, %.2f MiB/scene\n",
                   one["rss_bytes"].get<double>() / 1048576.0, o.memory_scenes,
                   many["rss_bytes"].get<double>() / 1048576.0, per_scene / 1048576.0);
    }
  }

  // Targets.
  std::string targets;
  {
    // The issue-16 latency targets, from the batching-on (or external)
    // rows: pinned for the end-to-end ones, shared for the shared-core p99.
    double p50_10 = -1, p99_10 = -1, p50_1 = -1, p99_shared = -1;
    for (const auto& l : report.json["latency"]) {
      if (l["batching"] != "on" && l["batching"] != "external") continue;
      const double p50 = l["latency"]["p50_ms"], p99 = l["latency"]["p99_ms"];
      if (l["placement"] == "pinned" && l["agents"] == 10) {
        p50_10 = p50;
        p99_10 = p99;
      }
      if (l["placement"] == "pinned" && l["agents"] == 1) p50_1 = p50;
      if (l["placement"] == "shared" && l["agents"] == 10) p99_shared = p99;
    }
    double p99_at_20k = -1;
    int64_t errors_at_20k = 0;
    for (const auto& t : report.json["throughput"]) {
      if (t["batching"] != "on" || t["placement"] != "pinned" ||
          t["agents"] != 10 || t["offered_agents_per_s"] != 20000)
        continue;
      p99_at_20k = t["latency"]["p99_ms"];
      for (const auto& [code, n] : t["codes"].items())
        if (code != "OK") errors_at_20k += n.get<int64_t>();
    }
    double best_on = 0, best_off = 0;
    for (const auto& t : report.json["throughput"]) {
      const double a = t["achieved_agents_per_s"];
      if (t["batching"] == "off") {
        best_off = std::max(best_off, a);
      } else {
        best_on = std::max(best_on, a);
      }
    }
    const auto row = [&](const std::string& name, const std::string& value,
                         bool measured, bool met) {
      absl::StrAppend(&targets, "| ", name, " | ", value, " | ",
                      !measured ? "not measured" : (met ? "met" : "**missed**"),
                      " |\n");
    };
    const std::string k = o.samples == 1 ? "" : absl::StrCat(" x ", o.samples, " samples");
    if (o.samples == 1) {
      row("p50 <= 1.0 ms, 10 agents, 50 req/s, pinned",
          absl::StrFormat("%.3f ms", p50_10), p50_10 >= 0, p50_10 >= 0 && p50_10 <= 1.0);
      row("p99 <= 3 ms, 10 agents, 50 req/s, pinned",
          absl::StrFormat("%.3f ms", p99_10), p99_10 >= 0, p99_10 >= 0 && p99_10 <= 3.0);
      row("p50 <= 0.6 ms, 1 agent, pinned", absl::StrFormat("%.3f ms", p50_1),
          p50_1 >= 0, p50_1 >= 0 && p50_1 <= 0.6);
      row("p99 <= 10 ms at 50 req/s, shared cores", absl::StrFormat("%.3f ms", p99_shared),
          p99_shared >= 0, p99_shared >= 0 && p99_shared <= 10.0);
      row("p99 <= 15 ms, no errors, 20,000 agent/s offered, pinned",
          absl::StrFormat("%.3f ms, %lld errors", p99_at_20k,
                          static_cast<long long>(errors_at_20k)),
          p99_at_20k >= 0, p99_at_20k >= 0 && p99_at_20k <= 15 && errors_at_20k == 0);
    } else {
      row(absl::StrCat("p50 <= 2.5 ms, 10 agents", k, ", pinned"),
          absl::StrFormat("%.3f ms", p50_10), p50_10 >= 0, p50_10 >= 0 && p50_10 <= 2.5);
    }
    row(">= 30,000 agent predictions/s with batching (any placement)",
        absl::StrFormat("%.0f /s (batching off: %.0f /s)", best_on, best_off),
        best_on > 0, best_on >= 30000);
    if (!report.json["reload"].empty()) {
      const auto& r = report.json["reload"][0];
      const double p2s = r["publish_to_first_response_max_s"];
      const double ratio = r["p99_ratio"];
      row("publish-to-serve < 1 s (max over publishes)",
          absl::StrFormat("%.3f s", p2s), p2s >= 0, p2s >= 0 && p2s < 1.0);
      row("p99 during reloads <= 1.2x steady", absl::StrFormat("%.2fx", ratio),
          ratio > 0, ratio > 0 && ratio <= 1.2);
    }
  }

  const double total_s = std::chrono::duration<double>(Clock::now() - t_begin).count();
  std::string text = absl::StrCat(
      "# dcm-bench serve\n\nMachine: ", MachineLine(),
      "; placements: pinned = dcm-server on CPU ", o.server_cpus,
      " and this load generator on CPU ", o.client_cpus,
      ", shared = both anywhere (sched_setaffinity on every thread). Model: ",
      o.config == "paper" ? "the paper's config (default ModelConfig: ResNet18 "
                            "MapEncoder_R width 64, pool 512)"
                          : "tiny config",
      ", one scene map of ", o.height, "x", o.width,
      " px. Open loop: constant arrival rate, latency from the scheduled send "
      "time (no coordinated omission), async gRPC; ",
      o.duration_s, " s per point after ", o.warmup_s,
      " s warm-up; latency histogram log-linear (1/64 buckets). Samples per "
      "agent: ",
      o.samples, ". Server flags: `", o.server_args.empty() ? "(defaults)" : o.server_args,
      "`. Server stage means (ms) come from the server's own "
      "`dcm_stage_seconds` histograms over the same interval. Run took ",
      absl::StrFormat("%.0f", total_s), " s.\n\n## Targets\n\n| target | measured | |\n|---|---|---|\n",
      targets,
      "\n## Latency at light load (",
      o.latency_rate, " req/s, at most ", o.latency_agent_rate,
      " agent predictions/s)\n\nPer-stage times are the server's own, per "
      "request (its x-dcm-server-timing trailer): send_lag = the load "
      "generator's lateness behind the schedule, validate = handler start to "
      "queued (map lookup included), queue = queued to compute start, inputs "
      "/ model / outputs = the compute call, response = the response message, "
      "transport = client latency from the send minus the server's total "
      "(gRPC, kernel, client threads), total = the latency. inline = share of "
      "requests computed on the gRPC thread.\n\n",
      LatencyTableHeader(), report.latency_rows,
      "\n## Throughput (offered agent predictions/s; a sweep stops at the first "
      "saturated point: achieved < 95% of offered or > 1% errors)\n\n",
      ThroughputTableHeader(), report.throughput_rows);
  if (!report.reload_rows.empty()) {
    absl::StrAppend(
        &text,
        "\n## Hot reload under load (batching on; every publish = the trainer's "
        "PublishModel of a paper-size model: weights + map, sha256, from this "
        "process)\n\nReload window = from the publish start to 0.5 s after the "
        "first response carrying the new map version; steady = every other "
        "request.\n\n| load | publishes | publish s (median) | publish-to-first-"
        "response s median / max | steady p50 / p99 ms | during reload p50 / "
        "p99 ms | p99 ratio | non-OK |\n|---|---|---|---|---|---|---|---|\n",
        report.reload_rows);
  }
  if (!report.memory_rows.empty()) {
    absl::StrAppend(&text,
                    "\n## Resident memory (VmRSS after a few predictions)\n\n| "
                    "scenes in store | serving | RSS MiB | GetStatus "
                    "resident MiB | start-up s (to port bound) |\n|---|---|---|---|---|\n",
                    report.memory_rows);
  }
  report.json["model"] = model_info;
  report.json["options"] = {{"agents", o.agents},
                            {"batching", o.batching},
                            {"placements", o.placements},
                            {"server_cpus", o.server_cpus},
                            {"client_cpus", o.client_cpus},
                            {"latency_rate", o.latency_rate},
                            {"latency_agent_rate", o.latency_agent_rate},
                            {"agent_rates", o.agent_rates},
                            {"duration_s", o.duration_s},
                            {"samples", o.samples},
                            {"server_args", o.server_args},
                            {"address", o.address}};
  report.json["machine"] = MachineLine();
  std::printf("%s", text.c_str());
  RETURN_IF_ERROR(WriteFileAtomically(o.out_path, text));
  std::string json_path = o.out_path;
  if (json_path.size() > 3 && json_path.substr(json_path.size() - 3) == ".md") {
    json_path.resize(json_path.size() - 3);
  }
  RETURN_IF_ERROR(WriteFileAtomically(json_path + ".json", report.json.dump(2) + "\n"));
  if (remove_work) {
    std::error_code ec;
    fs::remove_all(work, ec);
  }
  return absl::OkStatus();
}

}  // namespace dcm::bench
