// `dcm-bench serve`: latency, throughput, hot-reload and memory of
// dcm-server under an open-loop load (bench/load_generator.h), on the
// paper's model config with a realistically sized scene map. Starts its own
// dcm-server processes on temporary stores (batching on and off), or targets
// --address. Writes Markdown and JSON results.
#ifndef DCM_BENCH_SERVE_BENCH_H_
#define DCM_BENCH_SERVE_BENCH_H_

#include <string>
#include <vector>

#include "absl/status/status.h"

namespace dcm::bench {

struct ServeBenchOptions {
  // Target this running server instead of starting one (then only the
  // latency and throughput phases run; scene names the scene to predict on).
  std::string address;
  // The dcm-server binary; empty = dcm-server next to dcm-bench.
  std::string server_bin;
  // Extra dcm-server flags for every server started, space separated.
  std::string server_args;
  // Temporary stores and logs go here; empty = a fresh directory in /tmp,
  // removed at the end.
  std::string work_dir;
  // "paper" (the default ModelConfig) or "tiny".
  std::string config = "paper";
  std::string scene = "bench";
  int height = 576;
  int width = 720;
  // Agents per request.
  std::vector<int> agents = {1, 10, 100};
  // Server modes to measure: "on" (dynamic batching), "off" (--no-batching).
  std::vector<std::string> batching = {"on", "off"};
  // CPU placements measured against each server: "pinned" (the server's
  // threads on server_cpus, this load generator's on client_cpus) and
  // "shared" (both may run anywhere). With --address only this process is
  // placed.
  std::vector<std::string> placements = {"pinned", "shared"};
  std::string server_cpus = "1";
  std::string client_cpus = "0";
  // Latency phase (light load): latency_rate requests/s, lowered for large
  // requests so that agents x rate <= latency_agent_rate.
  double latency_rate = 50;
  double latency_agent_rate = 500;
  // Throughput phase: offered agent predictions per second (request rate =
  // this / agents). A sweep stops at the first saturated point; it goes past
  // the 30,000/s target so that the saturation point, not the sweep's end,
  // says what the server sustains.
  std::vector<double> agent_rates = {2000,  5000,  10000, 20000,
                                     30000, 40000, 50000};
  // Seconds per measured point, after warmup_s of the same load.
  double duration_s = 5;
  double warmup_s = 1;
  int samples = 1;
  // Reload phase (batching on): publish a new version every publish_every_s
  // seconds (0 = skip) while sending reload_agents-agent requests at
  // reload_rate requests/s for reload_duration_s.
  double publish_every_s = 4;
  double reload_duration_s = 24;
  int reload_agents = 10;
  double reload_rate = 200;
  // Memory phase: a server on a store with this many scenes (0 = skip).
  int memory_scenes = 100;
  // Markdown results (JSON beside it, .json).
  std::string out_path = "bench/results/serve.md";
};

// Runs the benchmark, prints the tables and writes the files.
absl::Status RunServeBench(const ServeBenchOptions& options);

}  // namespace dcm::bench

#endif  // DCM_BENCH_SERVE_BENCH_H_
