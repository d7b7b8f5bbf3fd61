// `dcm-bench predict`: where the time of serving::PredictWindows goes, at
// the paper's model config on one 576 x 720 map, without gRPC. Cases are
// "SxN" = S windows of N agents in one call (one batch of the server's
// batcher). Reports wall-clock medians, optionally a LibTorch profiler
// breakdown (self CPU time per op and input shapes), and can run one case
// under callgrind with collection only around the timed calls.
#ifndef DCM_BENCH_PREDICT_BENCH_H_
#define DCM_BENCH_PREDICT_BENCH_H_

#include <string>
#include <vector>

#include "absl/status/status.h"

namespace dcm::bench {

struct PredictBenchOptions {
  // "SxN": S windows of N agents per PredictWindows call.
  std::vector<std::string> cases = {"1x1", "1x10", "50x10", "1x100"};
  // Timed calls per case (after 3 warm-up calls), interleaved over cases.
  int reps = 30;
  // LibTorch intra-op threads.
  int threads = 1;
  int samples = 1;
  // > samples: draw this many per agent and keep `samples` on the map's
  // walkable ground (WindowInput::walkable_candidates).
  int walkable_candidates = 0;
  // Sleep this long before each timed call (0 = back to back): a server at
  // light load predicts after idle gaps, with whatever the caches kept.
  double gap_ms = 0;
  // Busy-wait the gap instead of sleeping (the CPU stays in this process).
  bool gap_spin = false;
  // Print the top ops by self CPU time per case (LibTorch legacy profiler,
  // `reps` extra calls per case).
  bool profile = false;
  // Toggle callgrind collection around the timed calls only (run under
  // valgrind --tool=callgrind --collect-atstart=no).
  bool callgrind = false;
  // Write every predicted point of the first call of each case here (text,
  // one "case sample agent step x y" line per point) to compare builds.
  std::string dump_path;
  // How this process allocates (common/allocator.h), for the printed header.
  std::string allocator;
};

absl::Status RunPredictBench(const PredictBenchOptions& options);

}  // namespace dcm::bench

#endif  // DCM_BENCH_PREDICT_BENCH_H_
