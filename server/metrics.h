// Metrics: the server's Prometheus registry and the counters GetStatus
// reports. Label cardinality is bounded: per-scene/version labels appear only
// for versions the manager has loaded (Prune drops the others), client-given
// scene names never become labels (fallback answers use scene="_fallback").
//
// Families:
//   dcm_stage_seconds{stage=queue|map_lookup|inference|total, scene,
//                     weights_version, map_version}           histogram
//   dcm_requests_total{method, code}                          counter
//   dcm_reloads_total{series_kind=weights|maps, result=ok|failed, reason}
//   dcm_reload_seconds{series_kind}                           histogram
//   dcm_resident_bytes, dcm_loaded_tensor_bytes, dcm_scenes_serving,
//   dcm_queue_depth                                           gauges
//   dcm_batch_agents                                          histogram
//   dcm_dropped_expired_total  windows answered DEADLINE_EXCEEDED before
//                              any compute (batcher Submit or queue) counter
//
// Thread-safe.
#ifndef DCM_SERVER_METRICS_H_
#define DCM_SERVER_METRICS_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "server/timing_metadata.h"

namespace dcm::server {

// Which servable a stage observation belongs to.
struct StageKey {
  std::string scene;  // "_fallback" for the map-free fallback
  int64_t weights_version = 0;
  int64_t map_version = 0;
  friend bool operator<(const StageKey& a, const StageKey& b) {
    return std::tie(a.scene, a.weights_version, a.map_version) <
           std::tie(b.scene, b.weights_version, b.map_version);
  }
};

struct StageSeconds {
  double queue = 0.0;
  double map_lookup = 0.0;
  double inference = 0.0;
  double total = 0.0;
  // The finer breakdown a Predict reports to a client that asks
  // (kServerTimingRequestKey): handler start -> queued (validation and
  // map lookup included), the compute call's parts (serving::PredictTiming),
  // and filling the response message.
  double validate = 0.0;
  double inputs = 0.0;
  double model = 0.0;
  double outputs = 0.0;
  double response = 0.0;
  int batch_agents = 0;
  bool computed_inline = false;
};

// The value of kServerTimingKey (server/timing_metadata.h):
// "validate=U,queue=U,inputs=U,model=U,outputs=U,response=U,total=U,
// batch_agents=N,inline=0|1" with U in microseconds (3 decimals).
std::string ServerTimingValue(const StageSeconds& seconds);

class Metrics {
 public:
  Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  // What a prometheus::Exposer would register: refreshes the gauges (through the
  // refresher) and then collects the registry.
  std::shared_ptr<prometheus::Collectable> collectable();

  // Called before every scrape and GetStatus to update the gauges (may be
  // null). Set once, before the exposer starts.
  void SetRefresher(std::function<void(Metrics&)> refresher);
  void Refresh();

  // `code` is a gRPC status code number (0..16).
  void RecordRequest(const std::string& method, int code);
  void ObserveStages(const StageKey& key, const StageSeconds& seconds);
  // series = "weights" or "maps/<scene>".
  void ObserveReload(const std::string& series, bool ok,
                     const std::string& reason, double seconds);
  void ObserveBatch(int agents);
  // Windows dropped because their deadline passed before compute.
  void ObserveExpired(int windows);

  void SetResidentBytes(int64_t bytes);
  void SetLoadedTensorBytes(int64_t bytes);
  void SetScenesServing(int scenes);
  void SetQueueDepth(int windows);
  // Drops the stage label sets of servables not in `loaded`.
  void Prune(const std::set<StageKey>& loaded);

  // Requests so far by code name ("OK", ...), codes with a count only.
  std::vector<std::pair<std::string, int64_t>> RequestsByCode() const;
  int64_t resident_bytes() const { return resident_bytes_.load(); }
  int64_t dropped_expired() const {
    return static_cast<int64_t>(dropped_expired_.Value());
  }

  // The text exposition of the registry (tests, GetStatus debugging).
  std::string SerializeText();

 private:
  class Collector;
  struct StageHistograms {
    prometheus::Histogram* queue;
    prometheus::Histogram* map_lookup;
    prometheus::Histogram* inference;
    prometheus::Histogram* total;
  };

  std::shared_ptr<prometheus::Registry> registry_;
  std::shared_ptr<Collector> collector_;
  prometheus::Family<prometheus::Histogram>& stage_family_;
  prometheus::Family<prometheus::Counter>& requests_family_;
  prometheus::Family<prometheus::Counter>& reloads_family_;
  prometheus::Family<prometheus::Histogram>& reload_seconds_family_;
  prometheus::Gauge& resident_bytes_gauge_;
  prometheus::Gauge& loaded_tensor_bytes_gauge_;
  prometheus::Gauge& scenes_serving_gauge_;
  prometheus::Gauge& queue_depth_gauge_;
  prometheus::Histogram& batch_agents_;
  prometheus::Counter& dropped_expired_;

  mutable absl::Mutex mu_;
  std::map<StageKey, StageHistograms> stages_ ABSL_GUARDED_BY(mu_);
  std::map<std::pair<std::string, int>, prometheus::Counter*> requests_
      ABSL_GUARDED_BY(mu_);
  std::function<void(Metrics&)> refresher_ ABSL_GUARDED_BY(mu_);
  absl::Mutex refresh_mu_;  // serialises refreshes
  std::array<std::atomic<int64_t>, 17> by_code_{};
  std::atomic<int64_t> resident_bytes_{0};
};

// Resident set size of this process from /proc/self/statm (0 if unknown).
int64_t ReadResidentBytes();

}  // namespace dcm::server

#endif  // DCM_SERVER_METRICS_H_
