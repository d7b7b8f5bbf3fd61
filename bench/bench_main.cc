// dcm-bench: benchmarks. `dcm-bench model` measures training throughput and
// inference latency of the learned model (the serving benchmarks come with
// the service).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>

#include "bench/model_bench.h"

int main(int argc, char** argv) {
  CLI::App app{"dcm-bench: benchmarks"};
  app.require_subcommand(1);
  dcm::bench::ModelBenchOptions model;
  CLI::App* model_cmd = app.add_subcommand(
      "model",
      "Training throughput and inference latency of the learned model");
  model_cmd->add_option("--rows", model.rows, "Rows to measure")
      ->delimiter(',')
      ->capture_default_str();
  model_cmd->add_option("--threads", model.threads, "Thread counts")
      ->delimiter(',')
      ->capture_default_str();
  model_cmd
      ->add_option("--train-steps", model.train_steps, "Timed training steps")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  model_cmd
      ->add_option("--predict-reps", model.predict_reps, "Timed predictions")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  model_cmd
      ->add_option("--out", model.out_path,
                   "Markdown results file (JSON beside it)")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "dcm-bench: error: %s (see --help)\n", e.what());
    return 2;
  }
  const absl::Status status = dcm::bench::RunModelBench(model);
  if (!status.ok()) {
    std::fprintf(stderr, "dcm-bench: error: %s\n",
                 std::string(status.message()).c_str());
    return 1;
  }
  return 0;
}
