#include "bench/serve_load.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "bench/load_generator.h"
#include "bench/server_timing.h"
#include "common/status.h"

namespace dcm::bench {
namespace {

// One load run with a warm-up first: the result, the server's stage means
// during the measured part (its /metrics) and the per-request breakdown
// (its timing trailers).
struct MeasuredRun {
  LoadResult load;
  nlohmann::json stages;
  StageBreakdown breakdown;
};

MeasuredRun Measure(const std::shared_ptr<grpc::Channel>& channel,
                    const std::string& metrics_address, LoadSpec spec,
                    double warmup_s) {
  spec.server_timing = true;
  if (warmup_s > 0) {
    LoadSpec warm = spec;
    warm.duration_s = warmup_s;
    RunOpenLoop(channel, warm);
  }
  const ServerCounters before = Scrape(metrics_address);
  MeasuredRun run;
  run.load = RunOpenLoop(channel, spec);
  run.stages = StageMeans(before, Scrape(metrics_address));
  std::vector<TimedRequest> timed;
  timed.reserve(run.load.completions.size());
  for (const Completion& c : run.load.completions) {
    if (c.code != 0) continue;
    timed.push_back({(c.completed_s - c.scheduled_s) * 1e6,
                     (c.completed_s - c.sent_s) * 1e6, c.server});
  }
  run.breakdown = Breakdown(timed);
  return run;
}

nlohmann::json BreakdownJson(const StageBreakdown& b) {
  nlohmann::json p50, p99, tail;
  for (size_t i = 0; i < kBreakdownStages.size(); ++i) {
    p50[kBreakdownStages[i]] = b.p50[i] / 1000.0;
    p99[kBreakdownStages[i]] = b.p99[i] / 1000.0;
    tail[kBreakdownStages[i]] = b.tail_mean[i] / 1000.0;
  }
  return {{"requests", b.requests},
          {"tail_requests", b.tail_requests},
          {"inline_share", b.inline_share},
          {"p50_ms", p50},
          {"p99_ms", p99},
          {"tail_mean_ms", tail}};
}

std::string BatchAgentsCell(const nlohmann::json& stages) {
  return stages.contains("batch_agents_mean")
             ? absl::StrFormat("%.1f", stages["batch_agents_mean"].get<double>())
             : "-";
}

}  // namespace

std::string LatencyTableHeader() {
  return absl::StrCat(
      "| batching | placement | agents | req/s | p50 ms | p90 | p99 | p99.9 | "
      "errors | p50 per stage: ",
      absl::StrJoin(kBreakdownStages, " / "),
      " ms | mean per stage of the requests >= p99 | mean batch agents | "
      "inline |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
}

std::string ThroughputTableHeader() {
  return "| batching | placement | agents | offered agent/s | achieved agent/s "
         "| achieved req/s | p50 ms | p99 | p99.9 | errors | server queue / "
         "map lookup / inference / total ms (means) | mean per stage of the "
         "requests >= p99 | mean batch agents | |\n"
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
}

absl::Status RunLoadPhases(const ServeBenchOptions& o, const std::string& mode,
                           const std::string& placement,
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
        absl::StrFormat("| %s | %s | %d | %.0f | %.3f | %.3f | %.3f | %.3f | "
                        "%s | %s | %s | %s | %.2f |\n",
                        mode, placement, agents, spec.rate, Ms(h.Quantile(0.5)),
                        Ms(h.Quantile(0.9)), Ms(h.Quantile(0.99)),
                        Ms(h.Quantile(0.999)), CodesCell(run.load.codes),
                        BreakdownCell(run.breakdown.p50),
                        BreakdownCell(run.breakdown.tail_mean),
                        BatchAgentsCell(run.stages), run.breakdown.inline_share));
    report.json["latency"].push_back({{"batching", mode},
                                      {"placement", placement},
                                      {"agents", agents},
                                      {"samples", o.samples},
                                      {"rate_rps", spec.rate},
                                      {"duration_s", spec.duration_s},
                                      {"latency", LatencyJson(h)},
                                      {"codes", run.load.codes},
                                      {"server_stages", run.stages},
                                      {"breakdown", BreakdownJson(run.breakdown)}});
    std::fprintf(stderr, "latency %s %s agents=%d: p50 %.3f ms p99 %.3f ms\n",
                 mode.c_str(), placement.c_str(), agents, Ms(h.Quantile(0.5)),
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
          absl::StrFormat("| %s | %s | %d | %.0f | %.0f | %.0f | %.3f | %.3f | "
                          "%.3f | %s | %s | %s | %s |%s\n",
                          mode, placement, agents, agent_rate, achieved_agents,
                          r.ok / window, Ms(h.Quantile(0.5)),
                          Ms(h.Quantile(0.99)), Ms(h.Quantile(0.999)),
                          CodesCell(r.codes), StageCell(run.stages),
                          BreakdownCell(run.breakdown.tail_mean),
                          BatchAgentsCell(run.stages),
                          saturated ? " saturated |" : " |"));
      report.json["throughput"].push_back(
          {{"batching", mode},
           {"placement", placement},
           {"agents", agents},
           {"samples", o.samples},
           {"offered_agents_per_s", agent_rate},
           {"offered_rps", spec.rate},
           {"achieved_agents_per_s", achieved_agents},
           {"achieved_rps", r.ok / window},
           {"elapsed_s", r.elapsed_s},
           {"max_send_lag_s", r.max_send_lag_s},
           {"latency", LatencyJson(h)},
           {"codes", r.codes},
           {"saturated", saturated},
           {"server_stages", run.stages},
           {"breakdown", BreakdownJson(run.breakdown)}});
      std::fprintf(stderr,
                   "throughput %s %s agents=%d offered %.0f/s: achieved %.0f "
                   "agent/s, p99 %.2f ms, errors %lld%s\n",
                   mode.c_str(), placement.c_str(), agents, agent_rate,
                   achieved_agents, Ms(h.Quantile(0.99)),
                   static_cast<long long>(errors),
                   saturated ? " (saturated)" : "");
      if (saturated) break;
    }
  }
  return absl::OkStatus();
}

}  // namespace dcm::bench
