#include "bench/predict_bench.h"

#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <thread>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <utility>

#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#define DCM_CALLGRIND_TOGGLE() CALLGRIND_TOGGLE_COLLECT
#else
#define DCM_CALLGRIND_TOGGLE() \
  do {                         \
  } while (0)
#endif

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "bench/histogram.h"
#include "common/status.h"
#include "predictor/deep_context_model.h"
#include "predictor/model_config.h"
#include "predictor/torch_call.h"
#include "serving/engine.h"
#include "serving/servable.h"

namespace dcm::bench {
namespace {

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

constexpr int64_t kHeight = 576, kWidth = 720;
constexpr double kScale = 15.0;  // pixels per normalised unit

struct Case {
  std::string name;
  int windows = 1;
  int agents = 1;
  std::vector<serving::WindowInput> inputs;
  std::vector<const serving::WindowInput*> ptrs;
  std::vector<double> ms;
};

absl::StatusOr<Case> ParseCase(const std::string& s) {
  std::vector<std::string> parts = absl::StrSplit(s, 'x');
  Case c;
  c.name = s;
  if (parts.size() != 2 || !absl::SimpleAtoi(parts[0], &c.windows) ||
      !absl::SimpleAtoi(parts[1], &c.agents) || c.windows < 1 ||
      c.agents < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("predict: case '", s, "' is not SxN (e.g. 50x10)"));
  }
  return c;
}

// Random walks of ~1 normalised unit per step inside the map, agents of a
// window within ~100 px of each other; fixed seeds (deterministic input and
// noise, identical across builds).
void FillCase(Case& c, const std::shared_ptr<const serving::Servable>& sv,
              int obs_len, int samples, int walkable_candidates,
              uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(60, kWidth - 60), uy(60, kHeight - 60),
      near(-50, 50);
  std::normal_distribution<double> step(0, 3), drift(0, 12);
  c.inputs.resize(c.windows);
  for (int w = 0; w < c.windows; ++w) {
    serving::WindowInput& in = c.inputs[w];
    in.servable = sv;
    in.num_samples = samples;
    in.walkable_candidates = walkable_candidates;
    in.seed = static_cast<uint64_t>(seed) * 1000 + w + 1;
    const double cx = ux(rng), cy = uy(rng);
    for (int a = 0; a < c.agents; ++a) {
      double x = cx + near(rng), y = cy + near(rng);
      const double dx = drift(rng), dy = drift(rng);
      std::vector<Point2> track;
      for (int t = 0; t < obs_len; ++t) {
        track.push_back({x, y});
        x += dx + step(rng);
        y += dy + step(rng);
      }
      in.observed.push_back(std::move(track));
    }
  }
  for (const auto& in : c.inputs) c.ptrs.push_back(&in);
}

std::string ShapesString(const std::vector<std::vector<int64_t>>& shapes) {
  std::string s;
  for (const auto& sh : shapes) {
    if (sh.empty()) continue;
    absl::StrAppend(&s, s.empty() ? "" : " ", "[");
    for (size_t d = 0; d < sh.size(); ++d)
      absl::StrAppend(&s, d == 0 ? "" : ",", sh[d]);
    absl::StrAppend(&s, "]");
  }
  return s;
}

// Self CPU time per (op, input shapes) over `reps` calls, top 25 printed.
void Profile(Case& c, int reps) {
  namespace prof = torch::profiler::impl;
  std::map<std::string, std::pair<double, int64_t>> self;  // us, count
  double total_us = 0;
  {
    torch::autograd::profiler::TLSLegacyProfilerGuard guard(
        prof::ProfilerConfig(prof::ProfilerState::CPU,
                             /*report_input_shapes=*/true),
        [&](const torch::autograd::profiler::thread_event_lists& lists) {
          for (const auto& list : lists) {
            struct Open {
              const torch::autograd::profiler::LegacyEvent* push;
              double child_us;
            };
            std::vector<Open> stack;
            for (const auto& e : list) {
              if (e.kindStr() == "push") {
                stack.push_back({&e, 0.0});
              } else if (e.kindStr() == "pop" && !stack.empty()) {
                const Open open = stack.back();
                stack.pop_back();
                const double us = open.push->cpuElapsedUs(e);
                const std::string key = absl::StrCat(
                    open.push->name(), " ", ShapesString(open.push->shapes()));
                auto& slot = self[key];
                slot.first += us - open.child_us;
                slot.second += 1;
                if (!stack.empty()) stack.back().child_us += us;
                else total_us += us;
              }
            }
          }
        });
    for (int r = 0; r < reps; ++r) {
      (void)serving::PredictWindows(absl::MakeConstSpan(c.ptrs));
    }
  }
  std::vector<std::pair<double, std::string>> rows;
  for (const auto& [k, v] : self) {
    rows.push_back({v.first, absl::StrFormat("%6.0f calls  %s",
                                             static_cast<double>(v.second) / reps,
                                             k)});
  }
  std::sort(rows.rbegin(), rows.rend());
  std::printf("\nprofile %s: op self time per call, ms (sum of top-level ops "
              "%.3f ms)\n",
              c.name.c_str(), total_us / 1000.0 / reps);
  for (size_t i = 0; i < rows.size() && i < 25; ++i) {
    std::printf("  %8.3f ms %5.1f%%  %s\n", rows[i].first / 1000.0 / reps,
                100.0 * rows[i].first / total_us, rows[i].second.c_str());
  }
}

}  // namespace

absl::Status RunPredictBench(const PredictBenchOptions& options) {
  serving::SetTorchThreads(options.threads);
  const predictor::ModelConfig config;  // the paper's config
  const fs::path dir =
      fs::temp_directory_path() /
      absl::StrCat("dcm-predict-bench-", ::getpid());
  std::shared_ptr<const serving::LoadedWeights> weights;
  std::shared_ptr<const serving::LoadedMap> map;
  {
    torch::manual_seed(1);
    ASSIGN_OR_RETURN(std::unique_ptr<predictor::DeepContextModel> model,
                     predictor::DeepContextModel::Create(
                         config, {predictor::MapSize{kHeight, kWidth}}));
    RETURN_IF_ERROR(model->Save(dir.string()));
    ASSIGN_OR_RETURN(weights, serving::LoadWeights(dir.string(), config, 1));
    ASSIGN_OR_RETURN(map, serving::LoadMap((dir / "maps/0/map.pt").string(),
                                           *weights, kHeight, kWidth));
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
  auto sv = std::make_shared<serving::Servable>();
  sv->scene.name = "bench";
  sv->scene.height = kHeight;
  sv->scene.width = kWidth;
  sv->scene.scale = kScale;
  sv->obs_len = config.obs_len;
  sv->pred_len = config.pred_len;
  sv->weights = weights;
  sv->map = map;

  std::vector<Case> cases;
  for (size_t i = 0; i < options.cases.size(); ++i) {
    ASSIGN_OR_RETURN(Case c, ParseCase(options.cases[i]));
    FillCase(c, sv, config.obs_len, options.samples,
             options.walkable_candidates, static_cast<uint32_t>(i + 1));
    cases.push_back(std::move(c));
  }
  std::ofstream dump;
  if (!options.dump_path.empty()) dump.open(options.dump_path);
  for (Case& c : cases) {
    for (int r = 0; r < 3; ++r) {
      absl::StatusOr<std::vector<serving::WindowSamples>> out =
          serving::PredictWindows(absl::MakeConstSpan(c.ptrs));
      if (!out.ok()) return out.status();
      if (r == 0 && dump.is_open()) {
        for (size_t w = 0; w < out->size(); ++w)
          for (size_t k = 0; k < (*out)[w].size(); ++k)
            for (size_t a = 0; a < (*out)[w][k].size(); ++a)
              for (size_t t = 0; t < (*out)[w][k][a].size(); ++t)
                dump << absl::StrFormat("%s %d %d %d %d %.9g %.9g\n", c.name,
                                        w, k, a, t, (*out)[w][k][a][t].x,
                                        (*out)[w][k][a][t].y);
      }
    }
  }
  if (options.callgrind) DCM_CALLGRIND_TOGGLE();
  for (int r = 0; r < options.reps; ++r) {
    for (Case& c : cases) {
      if (options.gap_ms > 0) {
        const auto gap = std::chrono::duration<double, std::milli>(options.gap_ms);
        if (options.gap_spin) {
          const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(gap);
          while (Clock::now() < until) {
          }
        } else {
          std::this_thread::sleep_for(gap);
        }
      }
      const auto t0 = Clock::now();
      absl::StatusOr<std::vector<serving::WindowSamples>> out =
          serving::PredictWindows(absl::MakeConstSpan(c.ptrs));
      const auto t1 = Clock::now();
      if (!out.ok()) return out.status();
      c.ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    }
  }
  if (options.callgrind) DCM_CALLGRIND_TOGGLE();
  std::printf("PredictWindows, paper config, %lldx%lld map, %d thread(s), %d "
              "sample(s)%s, %d calls per case (interleaved), %.1f ms idle "
              "before each\n",
              static_cast<long long>(kHeight), static_cast<long long>(kWidth),
              options.threads, options.samples,
              options.walkable_candidates > options.samples
                  ? absl::StrFormat(" kept of %d on walkable ground",
                                    options.walkable_candidates)
                        .c_str()
                  : "",
              options.reps, options.gap_ms);
  if (!options.allocator.empty()) std::printf("%s\n", options.allocator.c_str());
  std::printf("%-8s %8s %10s %10s %10s %14s\n", "case", "agents", "p50 ms",
              "p10 ms", "p90 ms", "agents/s @p50");
  for (const Case& c : cases) {
    const double p50 = Median(c.ms);
    const int agents = c.windows * c.agents;
    std::printf("%-8s %8d %10.3f %10.3f %10.3f %14.0f\n", c.name.c_str(),
                agents, p50, Quantile(c.ms, 0.1), Quantile(c.ms, 0.9),
                agents * 1000.0 / p50);
  }
  if (options.profile) {
    for (Case& c : cases) Profile(c, std::max(3, options.reps / 3));
  }
  return absl::OkStatus();
}

}  // namespace dcm::bench
