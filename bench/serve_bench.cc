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
#include "bench/load_generator.h"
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

double Ms(uint64_t ns) { return static_cast<double>(ns) / 1e6; }

// dcm-server on `store` (logs at warn level), waited for until it serves.
absl::StatusOr<std::unique_ptr<ServerProcess>> StartServer(
    const std::string& bin, const std::string& store,
    std::vector<std::string> extra, const std::string& log_prefix,
    double timeout_s) {
  extra.insert(extra.begin(), {"--log-level", "warn"});
  return ServerProcess::Start({.binary = bin,
                               .store = store,
                               .log_prefix = log_prefix,
                               .flags = std::move(extra)},
                              absl::Seconds(timeout_s));
}

absl::StatusOr<std::unique_ptr<client::Client>> ClientFor(
    const std::string& address) {
  client::ClientOptions options;
  options.address = address;
  options.deadline = absl::Seconds(30);
  return client::Client::Create(options);
}

// Waits until health "scene/<scene>" is SERVING.
absl::Status WaitSceneServing(client::Client& c, const std::string& scene,
                              double timeout_s) {
  const auto start = Clock::now();
  absl::Status last;
  while (std::chrono::duration<double>(Clock::now() - start).count() <
         timeout_s) {
    auto s = c.HealthCheck("scene/" + scene);
    if (s.ok() && *s == ::grpc::health::v1::HealthCheckResponse::SERVING) {
      return absl::OkStatus();
    }
    last = s.status();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return absl::DeadlineExceededError(
      absl::StrCat("scene ", scene, " not SERVING: ", last.ToString()));
}

// `variants` requests of `agents` agents each: walks of obs_len points at
// 2-10 px per step inside a height x width scene.
std::vector<v1::PredictRequest> MakeRequests(const std::string& scene,
                                             int agents, int obs_len,
                                             int height, int width, int samples,
                                             int variants, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(60, width - 60), uy(60, height - 60),
      speed(2, 10), angle(0, 2 * M_PI);
  std::normal_distribution<double> noise(0, 0.3);
  std::vector<v1::PredictRequest> out;
  for (int v = 0; v < variants; ++v) {
    v1::PredictRequest r;
    r.set_scene(scene);
    r.set_units(v1::UNITS_PIXELS);
    r.set_num_samples(samples);
    for (int a = 0; a < agents; ++a) {
      v1::AgentTrack* t = r.add_agents();
      t->set_id(absl::StrCat("a", a));
      double x = ux(rng), y = uy(rng);
      const double s = speed(rng), th = angle(rng);
      for (int i = 0; i < obs_len; ++i) {
        v1::Point* p = t->add_observed();
        p->set_x(std::clamp(x, 1.0, width - 2.0));
        p->set_y(std::clamp(y, 1.0, height - 2.0));
        x += s * std::cos(th) + noise(rng);
        y += s * std::sin(th) + noise(rng);
      }
    }
    out.push_back(std::move(r));
  }
  return out;
}

// Sums of the server's stage histograms (seconds) and batch sizes, from
// its /metrics text; differences of two scrapes give one run's means.
struct ServerCounters {
  std::map<std::string, double> stage_sum, stage_count;
  double batch_sum = 0, batch_count = 0;
};

ServerCounters ParseCounters(const std::string& text) {
  ServerCounters c;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    const bool is_sum = absl::StartsWith(line, "dcm_stage_seconds_sum{");
    const bool is_count = absl::StartsWith(line, "dcm_stage_seconds_count{");
    const size_t space = line.rfind(' ');
    if (space == absl::string_view::npos) continue;
    double value = 0;
    if (!absl::SimpleAtod(line.substr(space + 1), &value)) continue;
    if (is_sum || is_count) {
      const size_t at = line.find("stage=\"");
      if (at == absl::string_view::npos) continue;
      const size_t end = line.find('"', at + 7);
      const std::string stage(line.substr(at + 7, end - at - 7));
      (is_sum ? c.stage_sum : c.stage_count)[stage] += value;
    } else if (absl::StartsWith(line, "dcm_batch_agents_sum")) {
      c.batch_sum += value;
    } else if (absl::StartsWith(line, "dcm_batch_agents_count")) {
      c.batch_count += value;
    }
  }
  return c;
}

ServerCounters Scrape(const std::string& metrics_address) {
  if (metrics_address.empty()) return {};
  auto text = client::FetchMetrics(metrics_address);
  return text.ok() ? ParseCounters(*text) : ServerCounters{};
}

// Mean stage times (ms) and batch size between two scrapes.
nlohmann::json StageMeans(const ServerCounters& before,
                          const ServerCounters& after) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [stage, sum] : after.stage_sum) {
    const double n = after.stage_count.at(stage) -
                     (before.stage_count.count(stage) ? before.stage_count.at(stage) : 0);
    const double s =
        sum - (before.stage_sum.count(stage) ? before.stage_sum.at(stage) : 0);
    if (n > 0) j[stage + "_ms"] = 1000 * s / n;
  }
  const double bn = after.batch_count - before.batch_count;
  if (bn > 0) j["batch_agents_mean"] = (after.batch_sum - before.batch_sum) / bn;
  return j;
}

std::string StageCell(const nlohmann::json& s) {
  const auto get = [&](const char* k) {
    return s.contains(k) ? absl::StrFormat("%.3f", s[k].get<double>())
                         : std::string("-");
  };
  return absl::StrCat(get("queue_ms"), " / ", get("map_lookup_ms"), " / ",
                      get("inference_ms"), " / ", get("total_ms"));
}

std::string CodesCell(const std::map<std::string, int64_t>& codes) {
  std::vector<std::string> parts;
  for (const auto& [name, n] : codes) {
    if (name != "OK") parts.push_back(absl::StrCat(name, " ", n));
  }
  return parts.empty() ? "0" : absl::StrJoin(parts, ", ");
}

nlohmann::json LatencyJson(const LatencyHistogram& h) {
  return {{"count", h.count()},
          {"p50_ms", Ms(h.Quantile(0.5))},
          {"p90_ms", Ms(h.Quantile(0.9))},
          {"p99_ms", Ms(h.Quantile(0.99))},
          {"p999_ms", Ms(h.Quantile(0.999))},
          {"max_ms", Ms(h.max())},
          {"mean_ms", h.mean() / 1e6}};
}

std::string ServerBinary(const ServeBenchOptions& o) {
  if (!o.server_bin.empty()) return o.server_bin;
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  return (self.parent_path() / "dcm-server").string();
}

predictor::ModelConfig ConfigNamed(const std::string& name) {
  predictor::ModelConfig c;  // "paper": the default config
  if (name == "tiny") {
    c.resnet_base_width = 8;
    c.pool_hidden = 64;
    c.mlp_dim = 32;
  }
  return c;
}

RandomScene SceneOf(const std::string& name, int height, int width) {
  RandomScene s;
  s.name = name;
  s.height = height;
  s.width = width;
  s.scale = 25;
  s.world_from_pixel = std::array<double, 9>{0.04, 0, 0, 0, 0.04, 0, 0, 0, 1};
  return s;
}

// Everything measured, as JSON and Markdown rows.
struct Report {
  nlohmann::json json = {{"latency", nlohmann::json::array()},
                         {"throughput", nlohmann::json::array()},
                         {"reload", nlohmann::json::array()},
                         {"memory", nlohmann::json::object()}};
  std::string latency_rows, throughput_rows, reload_rows, memory_rows;
};

// One load run with a warm-up first; returns the result and the server's
// stage means during the measured part.
struct MeasuredRun {
  LoadResult load;
  nlohmann::json stages;
};

MeasuredRun Measure(const std::shared_ptr<grpc::Channel>& channel,
                    const std::string& metrics_address, LoadSpec spec,
                    double warmup_s) {
  if (warmup_s > 0) {
    LoadSpec warm = spec;
    warm.duration_s = warmup_s;
    RunOpenLoop(channel, warm);
  }
  const ServerCounters before = Scrape(metrics_address);
  MeasuredRun run;
  run.load = RunOpenLoop(channel, spec);
  run.stages = StageMeans(before, Scrape(metrics_address));
  return run;
}

// Latency and throughput phases against one server.
absl::Status RunLoadPhases(const ServeBenchOptions& o, const std::string& mode,
                           const std::string& address,
                           const std::string& metrics_address, Report& report) {
  ASSIGN_OR_RETURN(auto c, ClientFor(address));
  ASSIGN_OR_RETURN(const v1::GetStatusResponse status, c->GetStatus());
  const int obs_len = status.obs_len();
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  for (int agents : o.agents) {
    LoadSpec spec;
    spec.rate = std::min(o.latency_rate, o.latency_agent_rate / agents);
    spec.duration_s = o.duration_s;
    spec.requests = MakeRequests(o.scene, agents, obs_len, o.height, o.width,
                                 o.samples, 64, 7 + agents);
    MeasuredRun run = Measure(channel, metrics_address, spec, o.warmup_s);
    const LatencyHistogram& h = run.load.latency;
    absl::StrAppend(
        &report.latency_rows,
        absl::StrFormat("| %s | %d | %.0f | %.3f | %.3f | %.3f | %.3f | %.3f | "
                        "%s | %s | %s |\n",
                        mode, agents, spec.rate, Ms(h.Quantile(0.5)),
                        Ms(h.Quantile(0.9)), Ms(h.Quantile(0.99)),
                        Ms(h.Quantile(0.999)), h.mean() / 1e6,
                        CodesCell(run.load.codes), StageCell(run.stages),
                        run.stages.contains("batch_agents_mean")
                            ? absl::StrFormat(
                                  "%.1f", run.stages["batch_agents_mean"]
                                              .get<double>())
                            : "-"));
    report.json["latency"].push_back({{"batching", mode},
                                      {"agents", agents},
                                      {"rate_rps", spec.rate},
                                      {"duration_s", spec.duration_s},
                                      {"latency", LatencyJson(h)},
                                      {"codes", run.load.codes},
                                      {"server_stages", run.stages}});
    std::fprintf(stderr, "latency %s agents=%d: p50 %.3f ms p99 %.3f ms\n",
                 mode.c_str(), agents, Ms(h.Quantile(0.5)),
                 Ms(h.Quantile(0.99)));
  }
  for (int agents : o.agents) {
    const auto requests = MakeRequests(o.scene, agents, obs_len, o.height,
                                       o.width, o.samples, 64, 11 + agents);
    bool first = true;
    for (double agent_rate : o.agent_rates) {
      LoadSpec spec;
      spec.rate = agent_rate / agents;
      if (spec.rate < 1) continue;
      spec.duration_s = o.duration_s;
      spec.requests = requests;
      MeasuredRun run =
          Measure(channel, metrics_address, spec, first ? o.warmup_s : 0);
      first = false;
      const LoadResult& r = run.load;
      const double window = std::max(o.duration_s, r.elapsed_s);
      const double achieved_agents = r.ok * agents / window;
      const int64_t errors = r.scheduled - r.ok;
      const bool saturated = achieved_agents < 0.95 * agent_rate ||
                             errors > 0.01 * r.scheduled;
      const LatencyHistogram& h = r.latency;
      absl::StrAppend(
          &report.throughput_rows,
          absl::StrFormat("| %s | %d | %.0f | %.0f | %.0f | %.3f | %.3f | %.3f "
                          "| %s | %s | %s |%s\n",
                          mode, agents, agent_rate, achieved_agents,
                          r.ok / window, Ms(h.Quantile(0.5)),
                          Ms(h.Quantile(0.99)), Ms(h.Quantile(0.999)),
                          CodesCell(r.codes), StageCell(run.stages),
                          run.stages.contains("batch_agents_mean")
                              ? absl::StrFormat(
                                    "%.1f", run.stages["batch_agents_mean"]
                                                .get<double>())
                              : "-",
                          saturated ? " saturated |" : " |"));
      report.json["throughput"].push_back(
          {{"batching", mode},
           {"agents", agents},
           {"offered_agents_per_s", agent_rate},
           {"offered_rps", spec.rate},
           {"achieved_agents_per_s", achieved_agents},
           {"achieved_rps", r.ok / window},
           {"elapsed_s", r.elapsed_s},
           {"max_send_lag_s", r.max_send_lag_s},
           {"latency", LatencyJson(h)},
           {"codes", r.codes},
           {"saturated", saturated},
           {"server_stages", run.stages}});
      std::fprintf(stderr,
                   "throughput %s agents=%d offered %.0f/s: achieved %.0f "
                   "agent/s, p99 %.2f ms, errors %lld%s\n",
                   mode.c_str(), agents, agent_rate, achieved_agents,
                   Ms(h.Quantile(0.99)), static_cast<long long>(errors),
                   saturated ? " (saturated)" : "");
      if (saturated) break;
    }
  }
  return absl::OkStatus();
}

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

  if (!own_servers) {
    RETURN_IF_ERROR(RunLoadPhases(o, "external", o.address, "", report));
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
      RETURN_IF_ERROR(RunLoadPhases(o, mode, server->address(),
                                    server->metrics_address(), report));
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
    double p50_10 = -1;
    for (const auto& l : report.json["latency"]) {
      if (l["agents"] == 10 && (l["batching"] == "on" || l["batching"] == "external")) {
        p50_10 = l["latency"]["p50_ms"];
      }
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
    row("p50 <= 1 ms, 10 agents (batching on, light load)",
        absl::StrFormat("%.3f ms", p50_10), p50_10 >= 0, p50_10 >= 0 && p50_10 <= 1.0);
    row(">= 20,000 agent predictions/s with batching",
        absl::StrFormat("%.0f /s (batching off: %.0f /s)", best_on, best_off),
        best_on > 0, best_on >= 20000);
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
      "; client (this load generator) and dcm-server share it. Model: ",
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
      " agent predictions/s)\n\n| batching | agents | req/s | p50 ms | p90 "
      "| p99 | p99.9 | mean | errors | server queue / map lookup / inference / "
      "total ms | mean batch agents |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
      report.latency_rows,
      "\n## Throughput (offered agent predictions/s; a sweep stops at the first "
      "saturated point: achieved < 95% of offered or > 1% errors)\n\n| "
      "batching | agents | offered agent/s | achieved agent/s | achieved req/s "
      "| p50 ms | p99 | p99.9 | errors | server queue / map lookup / inference "
      "/ total ms | mean batch agents | |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
      report.throughput_rows);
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
