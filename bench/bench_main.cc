// dcm-bench: benchmarks. `dcm-bench model` measures training throughput and
// inference latency of the learned model; `dcm-bench serve` measures
// dcm-server under open-loop load (latency, throughput, hot reload, memory).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>

#include "bench/distributed_bench.h"
#include "bench/model_bench.h"
#include "bench/predict_bench.h"
#include "bench/serve_bench.h"
#include "common/allocator.h"

int main(int argc, char** argv) {
  const std::string allocator = dcm::TuneAllocatorForTensors();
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
  dcm::bench::DistributedBenchOptions distributed;
  CLI::App* distributed_cmd = app.add_subcommand(
      "distributed", "Epoch time of data-parallel training at 1 vs 2 ranks");
  distributed_cmd
      ->add_option("--data-root", distributed.data_root,
                   "ETH/UCY root (synthetic scenes when it does not exist)")
      ->capture_default_str();
  distributed_cmd->add_option("--row", distributed.row, "Row trained")
      ->capture_default_str();
  distributed_cmd->add_option("--ranks", distributed.ranks, "Rank counts")
      ->delimiter(',')
      ->capture_default_str();
  distributed_cmd
      ->add_option("--epochs", distributed.epochs, "Epochs per run")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  distributed_cmd
      ->add_option("--repetitions", distributed.repetitions,
                   "Runs per rank count (interleaved)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  distributed_cmd
      ->add_option("--out", distributed.out_path,
                   "Markdown results file (JSON beside it)")
      ->capture_default_str();

  dcm::bench::PredictBenchOptions predict;
  predict.allocator = allocator;
  CLI::App* predict_cmd = app.add_subcommand(
      "predict",
      "Where serving::PredictWindows spends its time (paper config, no gRPC)");
  predict_cmd->add_option("--cases", predict.cases, "SxN: S windows of N agents")
      ->delimiter(',')
      ->capture_default_str();
  predict_cmd->add_option("--reps", predict.reps, "Timed calls per case")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  predict_cmd->add_option("--threads", predict.threads, "LibTorch threads")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  predict_cmd->add_option("--gap-ms", predict.gap_ms,
                          "Idle milliseconds before each timed call")
      ->capture_default_str();
  predict_cmd->add_flag("--gap-spin", predict.gap_spin,
                        "Busy-wait the gap instead of sleeping");
  predict_cmd->add_option("--samples", predict.samples, "Samples per agent")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  predict_cmd
      ->add_option("--walkable-candidates", predict.walkable_candidates,
                   "Draw this many samples per agent and keep --samples on "
                   "the map's decoded walkable ground")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  predict_cmd->add_flag("--profile", predict.profile,
                        "Print a LibTorch profiler breakdown per case");
  predict_cmd->add_flag("--callgrind", predict.callgrind,
                        "Collect only the timed calls (run under valgrind "
                        "--tool=callgrind --collect-atstart=no)");
  predict_cmd->add_option("--dump", predict.dump_path,
                          "Write the first call's predictions here");

  dcm::bench::ServeBenchOptions serve;
  CLI::App* serve_cmd = app.add_subcommand(
      "serve",
      "dcm-server under open-loop load: latency, throughput with batching on "
      "and off, p99 during hot reloads, publish-to-serve time, memory");
  serve_cmd
      ->add_option("--address", serve.address,
                   "Target this running server (latency and throughput only)");
  serve_cmd->add_option("--server-bin", serve.server_bin,
                        "dcm-server binary (default: next to dcm-bench)");
  serve_cmd->add_option("--server-args", serve.server_args,
                        "Extra dcm-server flags, space separated");
  serve_cmd->add_option("--work-dir", serve.work_dir,
                        "Keep stores and server logs here (default: a "
                        "temporary directory, removed)");
  serve_cmd->add_option("--config", serve.config, "paper or tiny")
      ->capture_default_str()
      ->check(CLI::IsMember({"paper", "tiny"}));
  serve_cmd->add_option("--scene", serve.scene, "Scene name")
      ->capture_default_str();
  serve_cmd->add_option("--height", serve.height, "Scene map rows")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve_cmd->add_option("--width", serve.width, "Scene map columns")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve_cmd->add_option("--agents", serve.agents, "Agents per request")
      ->delimiter(',')
      ->capture_default_str();
  serve_cmd->add_option("--placements", serve.placements,
                        "CPU placements: pinned,shared")
      ->delimiter(',')
      ->capture_default_str();
  serve_cmd->add_option("--server-cpus", serve.server_cpus,
                        "CPUs of dcm-server when pinned (e.g. 1 or 1-3)")
      ->capture_default_str();
  serve_cmd->add_option("--client-cpus", serve.client_cpus,
                        "CPUs of this load generator when pinned")
      ->capture_default_str();
  serve_cmd->add_option("--batching", serve.batching, "Server modes: on,off")
      ->delimiter(',')
      ->capture_default_str();
  serve_cmd
      ->add_option("--latency-rate", serve.latency_rate,
                   "Requests/s of the light-load latency phase")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve_cmd
      ->add_option("--latency-agent-rate", serve.latency_agent_rate,
                   "Light-load cap on agents x requests/s")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve_cmd
      ->add_option("--agent-rates", serve.agent_rates,
                   "Offered agent predictions/s of the throughput sweep")
      ->delimiter(',')
      ->capture_default_str();
  serve_cmd->add_option("--duration", serve.duration_s, "Seconds per point")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve_cmd->add_option("--warmup", serve.warmup_s, "Warm-up seconds")
      ->capture_default_str();
  serve_cmd->add_option("--samples", serve.samples, "Samples per agent")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve_cmd
      ->add_option("--publish-every", serve.publish_every_s,
                   "Publish a new version every S seconds under load (0 = "
                   "skip the reload phase)")
      ->capture_default_str();
  serve_cmd
      ->add_option("--reload-duration", serve.reload_duration_s,
                   "Seconds of the reload phase")
      ->capture_default_str();
  serve_cmd
      ->add_option("--reload-rate", serve.reload_rate,
                   "Requests/s during the reload phase")
      ->capture_default_str();
  serve_cmd
      ->add_option("--reload-agents", serve.reload_agents,
                   "Agents per request during the reload phase")
      ->capture_default_str();
  serve_cmd
      ->add_option("--memory-scenes", serve.memory_scenes,
                   "Scenes of the memory measurement (0 = skip)")
      ->capture_default_str();
  serve_cmd
      ->add_option("--out", serve.out_path,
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
  const absl::Status status =
      distributed_cmd->parsed() ? dcm::bench::RunDistributedBench(distributed)
      : serve_cmd->parsed()     ? dcm::bench::RunServeBench(serve)
      : predict_cmd->parsed()   ? dcm::bench::RunPredictBench(predict)
                                : dcm::bench::RunModelBench(model);
  if (!status.ok()) {
    std::fprintf(stderr, "dcm-bench: error: %s\n",
                 std::string(status.message()).c_str());
    return 1;
  }
  return 0;
}
