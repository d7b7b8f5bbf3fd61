#include "bench/server_timing.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace dcm::bench {
namespace {

// Nearest-rank quantile of `v` (sorted in place): the value at rank
// ceil(q * n), where bench::Quantile (histogram.h) takes index floor(q * n).
double NearestRankQuantile(std::vector<double>& v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t rank = static_cast<size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::min(v.size() - 1, rank == 0 ? 0 : rank - 1)];
}

std::array<double, kBreakdownStages.size()> StagesOf(const TimedRequest& r) {
  const ServerTiming& s = *r.server;
  return {r.latency_us - r.latency_from_send_us,
          s.validate,
          s.queue,
          s.inputs,
          s.model,
          s.outputs,
          s.response,
          r.latency_from_send_us - s.total,
          r.latency_us};
}

}  // namespace

std::optional<ServerTiming> ParseServerTiming(std::string_view value) {
  std::map<std::string, double, std::less<>> fields;
  const absl::string_view text(value.data(), value.size());
  for (absl::string_view part : absl::StrSplit(text, ',', absl::SkipEmpty())) {
    const std::pair<absl::string_view, absl::string_view> kv =
        absl::StrSplit(part, absl::MaxSplits('=', 1));
    double v = 0;
    if (!absl::SimpleAtod(kv.second, &v) || !std::isfinite(v)) return std::nullopt;
    fields[std::string(kv.first)] = v;
  }
  ServerTiming t;
  const std::pair<const char*, double*> stages[] = {
      {"validate", &t.validate}, {"queue", &t.queue},       {"inputs", &t.inputs},
      {"model", &t.model},       {"outputs", &t.outputs},   {"response", &t.response},
      {"total", &t.total}};
  for (const auto& [name, out] : stages) {
    const auto it = fields.find(name);
    if (it == fields.end()) return std::nullopt;
    *out = it->second;
  }
  if (const auto it = fields.find("batch_agents"); it != fields.end())
    t.batch_agents = static_cast<int>(it->second);
  if (const auto it = fields.find("inline"); it != fields.end())
    t.computed_inline = it->second != 0;
  return t;
}

StageBreakdown Breakdown(const std::vector<TimedRequest>& requests) {
  StageBreakdown b;
  std::vector<const TimedRequest*> timed;
  for (const TimedRequest& r : requests)
    if (r.server.has_value()) timed.push_back(&r);
  b.requests = static_cast<int>(timed.size());
  if (timed.empty()) return b;
  std::vector<double> latency;
  for (const TimedRequest* r : timed) latency.push_back(r->latency_us);
  const double p99_latency = NearestRankQuantile(latency, 0.99);
  std::array<std::vector<double>, kBreakdownStages.size()> columns;
  int inline_count = 0;
  for (const TimedRequest* r : timed) {
    const auto stages = StagesOf(*r);
    for (size_t i = 0; i < stages.size(); ++i) columns[i].push_back(stages[i]);
    if (r->server->computed_inline) ++inline_count;
    if (r->latency_us >= p99_latency) {
      ++b.tail_requests;
      for (size_t i = 0; i < stages.size(); ++i) b.tail_mean[i] += stages[i];
    }
  }
  for (size_t i = 0; i < columns.size(); ++i) {
    b.p50[i] = NearestRankQuantile(columns[i], 0.5);
    b.p99[i] = NearestRankQuantile(columns[i], 0.99);
    b.tail_mean[i] /= b.tail_requests;
  }
  b.inline_share = static_cast<double>(inline_count) / b.requests;
  return b;
}

std::string BreakdownCell(
    const std::array<double, kBreakdownStages.size()>& values) {
  return absl::StrJoin(values, " / ", [](std::string* out, double us) {
    absl::StrAppend(out, absl::StrFormat("%.3f", us / 1000.0));
  });
}

}  // namespace dcm::bench
