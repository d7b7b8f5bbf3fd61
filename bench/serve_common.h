// What the phases of `dcm-bench serve` share (bench/serve_bench.cc runs them,
// bench/serve_load.cc holds the latency and throughput phases): starting a
// server, making requests, reading the server's /metrics, and the report.
#ifndef DCM_BENCH_SERVE_COMMON_H_
#define DCM_BENCH_SERVE_COMMON_H_

#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "bench/histogram.h"
#include "bench/publish_random.h"
#include "bench/serve_bench.h"
#include "bench/server_process.h"
#include "client/client.h"
#include "dcm/v1/dcm.pb.h"
#include "predictor/model_config.h"

namespace dcm::bench {

double Ms(uint64_t ns);

// dcm-server on `store` (logs at warn level), waited for until it serves.
absl::StatusOr<std::unique_ptr<ServerProcess>> StartServer(
    const std::string& bin, const std::string& store,
    std::vector<std::string> extra, const std::string& log_prefix,
    double timeout_s);

absl::StatusOr<std::unique_ptr<client::Client>> ClientFor(
    const std::string& address);

// Waits until health "scene/<scene>" is SERVING.
absl::Status WaitSceneServing(client::Client& c, const std::string& scene,
                              double timeout_s);

// `variants` requests of `agents` agents each: walks of obs_len points at
// 2-10 px per step inside a height x width scene.
std::vector<v1::PredictRequest> MakeRequests(const std::string& scene,
                                             int agents, int obs_len,
                                             int height, int width, int samples,
                                             int variants, uint64_t seed);

// Sums of the server's stage histograms (seconds) and batch sizes, from
// its /metrics text; differences of two scrapes give one run's means.
struct ServerCounters {
  std::map<std::string, double> stage_sum, stage_count;
  double batch_sum = 0, batch_count = 0;
};
ServerCounters ParseCounters(const std::string& text);
ServerCounters Scrape(const std::string& metrics_address);

// Mean stage times (ms) and batch size between two scrapes.
nlohmann::json StageMeans(const ServerCounters& before,
                          const ServerCounters& after);
std::string StageCell(const nlohmann::json& s);
std::string CodesCell(const std::map<std::string, int64_t>& codes);
nlohmann::json LatencyJson(const LatencyHistogram& h);

std::string ServerBinary(const ServeBenchOptions& o);
predictor::ModelConfig ConfigNamed(const std::string& name);
RandomScene SceneOf(const std::string& name, int height, int width);

// Everything measured, as JSON and Markdown rows.
struct Report {
  nlohmann::json json = {{"latency", nlohmann::json::array()},
                         {"throughput", nlohmann::json::array()},
                         {"reload", nlohmann::json::array()},
                         {"memory", nlohmann::json::object()}};
  std::string latency_rows, throughput_rows, reload_rows, memory_rows;
};

}  // namespace dcm::bench

#endif  // DCM_BENCH_SERVE_COMMON_H_
