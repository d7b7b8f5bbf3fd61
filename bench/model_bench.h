// `dcm-bench model`: training throughput and inference latency of the
// learned model at the paper's sizes, on synthetic tensors.
#ifndef DCM_BENCH_MODEL_BENCH_H_
#define DCM_BENCH_MODEL_BENCH_H_

#include <string>
#include <vector>

#include "absl/status/status.h"

namespace dcm::bench {

struct ModelBenchOptions {
  // Rows to measure (predictor::ModelConfigForRow names).
  std::vector<std::string> rows = {"sgan-p", "ours"};
  // Thread counts, measured side by side in one run.
  std::vector<int> threads = {1, 2};
  // Timed training steps per (row, threads), after 2 warm-up steps.
  int train_steps = 10;
  // Timed predictions per (row, threads, agents), after 5 warm-up calls.
  int predict_reps = 50;
  // Agents per window for the inference measurement.
  std::vector<int> agents = {1, 8, 64};
  // Training windows per epoch used to convert step time into epoch time
  // (2,144: the five real scenes' training split).
  int epoch_windows = 2144;
  // Write the Markdown table here, and JSON beside it (.json).
  std::string out_path = "bench/results/model.md";
};

// Runs the benchmark, prints the table and writes the files.
absl::Status RunModelBench(const ModelBenchOptions& options);

}  // namespace dcm::bench

#endif  // DCM_BENCH_MODEL_BENCH_H_
