#include "server/metrics.h"

#include <unistd.h>

#include <fstream>

#include <prometheus/text_serializer.h>

#include "absl/strings/str_format.h"

#include "server/status_util.h"

namespace dcm::server {
namespace {

prometheus::Histogram::BucketBoundaries ExponentialBuckets(double start,
                                                           double factor,
                                                           int count) {
  prometheus::Histogram::BucketBoundaries b;
  double v = start;
  for (int i = 0; i < count; ++i, v *= factor) b.push_back(v);
  return b;
}

const prometheus::Histogram::BucketBoundaries& StageBuckets() {
  // 20 us .. ~10 s.
  static const auto* const kBuckets =
      new prometheus::Histogram::BucketBoundaries(
          ExponentialBuckets(20e-6, 2.0, 20));
  return *kBuckets;
}

}  // namespace

std::string ServerTimingValue(const StageSeconds& s) {
  const auto us = [](double seconds) { return seconds * 1e6; };
  return absl::StrFormat(
      "validate=%.3f,queue=%.3f,inputs=%.3f,model=%.3f,outputs=%.3f,"
      "response=%.3f,total=%.3f,batch_agents=%d,inline=%d",
      us(s.validate), us(s.queue), us(s.inputs), us(s.model), us(s.outputs),
      us(s.response), us(s.total), s.batch_agents, s.computed_inline ? 1 : 0);
}

class Metrics::Collector : public prometheus::Collectable {
 public:
  explicit Collector(Metrics* metrics) : metrics_(metrics) {}
  std::vector<prometheus::MetricFamily> Collect() const override {
    metrics_->Refresh();
    return metrics_->registry_->Collect();
  }

 private:
  Metrics* const metrics_;
};

Metrics::Metrics()
    : registry_(std::make_shared<prometheus::Registry>()),
      collector_(std::make_shared<Collector>(this)),
      stage_family_(prometheus::BuildHistogram()
                        .Name("dcm_stage_seconds")
                        .Help("Seconds per request stage (queue, map_lookup, "
                              "inference, total) by scene and versions")
                        .Register(*registry_)),
      requests_family_(prometheus::BuildCounter()
                           .Name("dcm_requests_total")
                           .Help("RPCs by method and gRPC status code")
                           .Register(*registry_)),
      reloads_family_(prometheus::BuildCounter()
                          .Name("dcm_reloads_total")
                          .Help("Version load attempts by series kind, "
                                "result and failure reason")
                          .Register(*registry_)),
      reload_seconds_family_(prometheus::BuildHistogram()
                                 .Name("dcm_reload_seconds")
                                 .Help("Seconds to verify, load and warm up "
                                       "one version")
                                 .Register(*registry_)),
      resident_bytes_gauge_(prometheus::BuildGauge()
                                .Name("dcm_resident_bytes")
                                .Help("Resident set size of the server")
                                .Register(*registry_)
                                .Add({})),
      loaded_tensor_bytes_gauge_(prometheus::BuildGauge()
                                     .Name("dcm_loaded_tensor_bytes")
                                     .Help("Bytes of loaded weights and map "
                                           "tensors")
                                     .Register(*registry_)
                                     .Add({})),
      scenes_serving_gauge_(prometheus::BuildGauge()
                                .Name("dcm_scenes_serving")
                                .Help("Scenes with a ready {weights, map} "
                                      "pair")
                                .Register(*registry_)
                                .Add({})),
      queue_depth_gauge_(prometheus::BuildGauge()
                             .Name("dcm_queue_depth")
                             .Help("Windows waiting in the batching queue")
                             .Register(*registry_)
                             .Add({})),
      batch_agents_(prometheus::BuildHistogram()
                        .Name("dcm_batch_agents")
                        .Help("Agents per computed batch")
                        .Register(*registry_)
                        .Add({}, ExponentialBuckets(1, 2, 12))),
      dropped_expired_(prometheus::BuildCounter()
                           .Name("dcm_dropped_expired_total")
                           .Help("Windows answered DEADLINE_EXCEEDED before "
                                 "any compute was spent on them")
                           .Register(*registry_)
                           .Add({})) {
  for (auto& c : by_code_) c.store(0);
}

std::shared_ptr<prometheus::Collectable> Metrics::collectable() {
  return collector_;
}

void Metrics::SetRefresher(std::function<void(Metrics&)> refresher) {
  absl::MutexLock lock(&mu_);
  refresher_ = std::move(refresher);
}

void Metrics::Refresh() {
  std::function<void(Metrics&)> refresher;
  {
    absl::MutexLock lock(&mu_);
    refresher = refresher_;
  }
  absl::MutexLock lock(&refresh_mu_);
  SetResidentBytes(ReadResidentBytes());
  if (refresher) refresher(*this);
}

void Metrics::RecordRequest(const std::string& method, int code) {
  if (code < 0 || code > 16) code = 2;  // UNKNOWN
  by_code_[code].fetch_add(1);
  prometheus::Counter* counter;
  {
    absl::MutexLock lock(&mu_);
    auto& slot = requests_[{method, code}];
    if (slot == nullptr) {
      slot = &requests_family_.Add(
          {{"method", method},
           {"code", GrpcCodeName(static_cast<grpc::StatusCode>(code))}});
    }
    counter = slot;
  }
  counter->Increment();
}

void Metrics::ObserveStages(const StageKey& key, const StageSeconds& seconds) {
  StageHistograms h;
  {
    absl::MutexLock lock(&mu_);
    auto it = stages_.find(key);
    if (it == stages_.end()) {
      auto add = [&](const char* stage) {
        return &stage_family_.Add(
            {{"stage", stage},
             {"scene", key.scene},
             {"weights_version", std::to_string(key.weights_version)},
             {"map_version", std::to_string(key.map_version)}},
            StageBuckets());
      };
      it = stages_
               .emplace(key, StageHistograms{add("queue"), add("map_lookup"),
                                             add("inference"), add("total")})
               .first;
    }
    h = it->second;
    // Observe under the lock so Prune cannot remove a histogram in use.
    h.queue->Observe(seconds.queue);
    h.map_lookup->Observe(seconds.map_lookup);
    h.inference->Observe(seconds.inference);
    h.total->Observe(seconds.total);
  }
}

void Metrics::ObserveReload(const std::string& series, bool ok,
                            const std::string& reason, double seconds) {
  const std::string kind = series.rfind("maps", 0) == 0 ? "maps" : "weights";
  reloads_family_
      .Add({{"series_kind", kind},
            {"result", ok ? "ok" : "failed"},
            {"reason", ok ? "" : (reason.empty() ? "other" : reason)}})
      .Increment();
  reload_seconds_family_
      .Add({{"series_kind", kind}}, ExponentialBuckets(1e-3, 2.0, 18))
      .Observe(seconds);
}

void Metrics::ObserveBatch(int agents) { batch_agents_.Observe(agents); }

void Metrics::ObserveExpired(int windows) { dropped_expired_.Increment(windows); }

void Metrics::SetResidentBytes(int64_t bytes) {
  resident_bytes_.store(bytes);
  resident_bytes_gauge_.Set(static_cast<double>(bytes));
}
void Metrics::SetLoadedTensorBytes(int64_t bytes) {
  loaded_tensor_bytes_gauge_.Set(static_cast<double>(bytes));
}
void Metrics::SetScenesServing(int scenes) {
  scenes_serving_gauge_.Set(scenes);
}
void Metrics::SetQueueDepth(int windows) { queue_depth_gauge_.Set(windows); }

void Metrics::Prune(const std::set<StageKey>& loaded) {
  absl::MutexLock lock(&mu_);
  for (auto it = stages_.begin(); it != stages_.end();) {
    if (it->first.scene == "_fallback" || loaded.count(it->first) > 0) {
      ++it;
      continue;
    }
    stage_family_.Remove(it->second.queue);
    stage_family_.Remove(it->second.map_lookup);
    stage_family_.Remove(it->second.inference);
    stage_family_.Remove(it->second.total);
    it = stages_.erase(it);
  }
}

std::vector<std::pair<std::string, int64_t>> Metrics::RequestsByCode() const {
  std::vector<std::pair<std::string, int64_t>> out;
  for (int code = 0; code <= 16; ++code) {
    const int64_t n = by_code_[code].load();
    if (n > 0)
      out.emplace_back(GrpcCodeName(static_cast<grpc::StatusCode>(code)), n);
  }
  return out;
}

std::string Metrics::SerializeText() {
  prometheus::TextSerializer serializer;
  return serializer.Serialize(collector_->Collect());
}

int64_t ReadResidentBytes() {
  std::ifstream in("/proc/self/statm");
  int64_t size = 0, resident = 0;
  if (!(in >> size >> resident)) return 0;
  return resident * static_cast<int64_t>(::sysconf(_SC_PAGESIZE));
}

}  // namespace dcm::server
