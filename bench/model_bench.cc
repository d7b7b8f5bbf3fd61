#include "bench/model_bench.h"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "bench/histogram.h"
#include "common/file.h"
#include "common/status.h"
#include "predictor/deep_context_model.h"
#include "predictor/model_config.h"
#include "predictor/torch_call.h"
#include "trainer/train_step.h"

namespace dcm::bench {
namespace {

using predictor::TrajectoryBatch;
using Clock = std::chrono::steady_clock;

// The paper's scenes: eth 480 x 640, the other four 576 x 720.
const std::vector<predictor::MapSize> kScenes = {
    {480, 640}, {576, 720}, {576, 720}, {576, 720}, {576, 720}};
// Mean agents per window over the five real scenes (23,790 samples in
// 3,756 windows).
constexpr int kAgentsPerWindow = 6;
constexpr int kBatchWindows = 32;

// Random-walk windows: `windows` windows of `agents` agents, 18 steps of
// ~15 px, inside scene `window % scenes`.
TrajectoryBatch MakeBatch(int windows, int agents, bool with_future) {
  const int64_t b = static_cast<int64_t>(windows) * agents;
  torch::Tensor start =
      torch::rand({b, 2}) * torch::tensor({600.0f, 440.0f}) + 20;
  torch::Tensor steps =
      torch::randn({18, b, 2}) * 3 + torch::randn({1, b, 2}) * 12;
  steps[0].zero_();
  const torch::Tensor abs = start.unsqueeze(0) + steps.cumsum(0);
  const torch::Tensor rel = torch::cat(
      {torch::zeros({1, b, 2}), abs.slice(0, 1) - abs.slice(0, 0, 17)});
  TrajectoryBatch batch;
  batch.obs_abs = abs.slice(0, 0, 10).contiguous();
  batch.obs_rel = rel.slice(0, 0, 10).contiguous();
  if (with_future) {
    batch.pred_abs = abs.slice(0, 10).contiguous();
    batch.pred_rel = rel.slice(0, 10).contiguous();
  }
  std::vector<int64_t> scene(b), sse(2 * windows);
  for (int w = 0; w < windows; ++w) {
    for (int a = 0; a < agents; ++a)
      scene[w * agents + a] = w % static_cast<int>(kScenes.size());
    sse[2 * w] = static_cast<int64_t>(w) * agents;
    sse[2 * w + 1] = static_cast<int64_t>(w + 1) * agents;
  }
  batch.scene = torch::tensor(scene);
  batch.scale = torch::full({b}, 15.0f);
  batch.seq_start_end = torch::tensor(sse).view({windows, 2});
  return batch;
}

std::string BlasInfo() {
  std::string config = torch::show_config();
  const size_t at = config.find("BLAS_INFO=");
  std::string info =
      at == std::string::npos
          ? "?"
          : config.substr(at + 10, config.find(',', at) - at - 10);
  std::ifstream maps("/proc/self/maps");
  std::string line, library = "?";
  while (std::getline(maps, line)) {
    const size_t p = line.find("libopenblas");
    const size_t q = line.find("libblas");
    if (p != std::string::npos || q != std::string::npos) {
      library = line.substr(line.find('/'));
      break;
    }
  }
  return absl::StrCat("torch BLAS_INFO=", info, "; loaded: ", library);
}

}  // namespace

static absl::Status RunModelBenchImpl(const ModelBenchOptions& options) {
  {
    nlohmann::json results = nlohmann::json::array();
    std::string table =
        "| row | threads | train step median (s) | windows/s | s per epoch "
        "(2,144 windows) | "
        "predict 1 agent p50 / p90 (ms) | 8 agents | 64 agents "
        "|\n|---|---|---|---|---|---|---|---|\n";
    for (const std::string& row : options.rows) {
      ASSIGN_OR_RETURN(predictor::ModelConfig config,
                       predictor::ModelConfigForRow(row));
      for (int threads : options.threads) {
        at::set_num_threads(threads);
        torch::manual_seed(1);
        ASSIGN_OR_RETURN(auto model,
                         predictor::DeepContextModel::Create(config, kScenes));
        std::vector<predictor::SceneAuxInputs> aux;
        for (size_t s = 0; s < kScenes.size(); ++s) {
          predictor::SceneAuxInputs a;
          a.scene = static_cast<int64_t>(s);
          a.image = torch::rand({3, kScenes[s].height, kScenes[s].width});
          a.labels =
              torch::randint(-1, 2, {2, kScenes[s].height, kScenes[s].width})
                  .to(torch::kFloat);
          aux.push_back(a);
        }
        at::Generator generator = at::detail::createCPUGenerator(7);
        auto g_opt = trainer::MakeGeneratorOptimizer(*model, 5e-3, 1.0, 0.0);
        torch::optim::Adam d_opt(model->discriminator_parameters(),
                                 torch::optim::AdamOptions(5e-3));
        const TrajectoryBatch batch =
            MakeBatch(kBatchWindows, kAgentsPerWindow, true);
        model->train(true);
        std::vector<double> step_seconds;
        for (int i = 0; i < options.train_steps + 2; ++i) {
          const auto t0 = Clock::now();
          trainer::TrainStep(*model, batch, aux, generator, *g_opt, d_opt, 0,
                             0);
          if (i >= 2)
            step_seconds.push_back(
                std::chrono::duration<double>(Clock::now() - t0).count());
        }
        model->train(false);
        nlohmann::json predict = nlohmann::json::object();
        std::string predict_cells;
        for (int agents : options.agents) {
          const TrajectoryBatch one = MakeBatch(1, agents, false);
          std::vector<double> ms;
          for (int i = 0; i < options.predict_reps + 5; ++i) {
            const auto t0 = Clock::now();
            auto pred = model->Predict(one, 1, generator);
            if (!pred.ok()) return pred.status();
            if (i >= 5)
              ms.push_back(
                  std::chrono::duration<double, std::milli>(Clock::now() - t0)
                      .count());
          }
          predict[std::to_string(agents)] = {{"p50_ms", Median(ms)},
                                             {"p90_ms", Quantile(ms, 0.9)}};
          absl::StrAppend(
              &predict_cells,
              absl::StrFormat(" %.2f / %.2f |", Median(ms), Quantile(ms, 0.9)));
        }
        const double step = Median(step_seconds);
        const double steps_per_epoch = std::ceil(
            static_cast<double>(options.epoch_windows) / kBatchWindows);
        absl::StrAppend(
            &table, absl::StrFormat("| %s | %d | %.3f | %.0f | %.0f |%s\n", row,
                                    threads, step, kBatchWindows / step,
                                    steps_per_epoch * step, predict_cells));
        results.push_back({{"row", row},
                           {"threads", threads},
                           {"train_step_median_s", step},
                           {"train_steps", step_seconds},
                           {"windows_per_s", kBatchWindows / step},
                           {"epoch_seconds", steps_per_epoch * step},
                           {"predict", predict}});
        std::fprintf(stderr, "measured %s, %d thread(s)\n", row.c_str(),
                     threads);
      }
    }
    const std::string header = absl::StrCat(
        "# dcm-bench model\n\nMachine: 2 cores, 24 GiB; ", BlasInfo(),
        ". Batch ", kBatchWindows, " windows x ", kAgentsPerWindow,
        " agents, five maps at the paper's sizes (eth 480x640, "
        "others 576x720), default model config (MapEncoder_R = ResNet18 width "
        "64, 2 aux patches of "
        "64 px per scene per step). Train step = one D step + one G step; "
        "medians over ",
        options.train_steps,
        " steps after 2 warm-up steps. Predict = one window, one sample, ",
        options.predict_reps,
        " calls after 5 warm-up calls. Threads measured side by side in one "
        "run.\n\n");
    const std::string text = header + table;
    std::printf("%s", text.c_str());
    RETURN_IF_ERROR(WriteFileAtomically(options.out_path, text));
    std::string json_path = options.out_path;
    if (json_path.size() > 3 && json_path.substr(json_path.size() - 3) == ".md")
      json_path.resize(json_path.size() - 3);
    return WriteFileAtomically(
        json_path + ".json",
        nlohmann::json{{"blas", BlasInfo()}, {"results", results}}.dump(2) +
            "\n");
  }
}

absl::Status RunModelBench(const ModelBenchOptions& options) {
  return predictor::TorchCall("dcm-bench model",
                              [&] { return RunModelBenchImpl(options); });
}

}  // namespace dcm::bench
