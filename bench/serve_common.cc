#include "bench/serve_common.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <random>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace dcm::bench {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

}  // namespace

double Ms(uint64_t ns) { return static_cast<double>(ns) / 1e6; }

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


}  // namespace dcm::bench
