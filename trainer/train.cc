// The training loop and the learned WindowPredictor. The only trainer file
// (with learned_maps.cc) that includes LibTorch; exceptions from LibTorch are
// caught at the three public entry points below.
#include "trainer/train.h"

#include <spdlog/spdlog.h>
#include <torch/torch.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <numeric>
#include <opencv2/core.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/file.h"
#include "common/rng.h"
#include "common/status.h"
#include "maps/labels.h"
#include "maps/render.h"
#include "predictor/deep_context_model.h"
#include "predictor/losses.h"
#include "predictor/sample_selection.h"
#include "predictor/torch_archive.h"
#include "predictor/torch_call.h"
#include "trainer/distributed.h"
#include "trainer/distributed_sync.h"
#include "trainer/plots.h"
#include "trainer/train_step.h"

namespace dcm::trainer {
namespace {

using predictor::DeepContextModel;
using predictor::ModelConfig;
using predictor::TorchCall;
using predictor::TrajectoryBatch;

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// A window together with the model's index of its scene.
struct WindowRef {
  const Window* window;
  int64_t scene;
};

// Builds the batch of `refs`. With `observed_only` the futures stay
// undefined (inference).
TrajectoryBatch BuildBatch(const std::vector<WindowRef>& refs,
                           const std::vector<double>& scales, int obs_len,
                           int pred_len, bool observed_only) {
  int64_t agents = 0;
  for (const WindowRef& r : refs)
    agents += static_cast<int64_t>(r.window->agents.size());
  const int seq = obs_len + pred_len;
  std::vector<float> abs(static_cast<size_t>(seq) * agents * 2);
  std::vector<int64_t> scene(agents), sse(refs.size() * 2);
  std::vector<float> scale(agents);
  int64_t b = 0;
  for (size_t w = 0; w < refs.size(); ++w) {
    sse[2 * w] = b;
    for (const AgentWindow& a : refs[w].window->agents) {
      for (int t = 0; t < seq; ++t) {
        abs[(static_cast<size_t>(t) * agents + b) * 2] =
            static_cast<float>(a.pixel[t].x);
        abs[(static_cast<size_t>(t) * agents + b) * 2 + 1] =
            static_cast<float>(a.pixel[t].y);
      }
      scene[b] = refs[w].scene;
      scale[b] = static_cast<float>(scales[refs[w].scene]);
      ++b;
    }
    sse[2 * w + 1] = b;
  }
  const torch::Tensor all =
      torch::from_blob(abs.data(), {seq, agents, 2}).clone();
  torch::Tensor rel = torch::zeros_like(all);
  rel.slice(0, 1) = all.slice(0, 1) - all.slice(0, 0, seq - 1);
  TrajectoryBatch batch;
  batch.obs_abs = all.slice(0, 0, obs_len).contiguous();
  batch.obs_rel = rel.slice(0, 0, obs_len).contiguous();
  batch.obs_rel[0].zero_();
  if (!observed_only) {
    batch.pred_abs = all.slice(0, obs_len).contiguous();
    batch.pred_rel = rel.slice(0, obs_len).contiguous();
  }
  batch.scene = torch::from_blob(scene.data(), {agents}, torch::kInt64).clone();
  batch.scale = torch::from_blob(scale.data(), {agents}).clone();
  batch.seq_start_end =
      torch::from_blob(sse.data(), {static_cast<int64_t>(refs.size()), 2},
                       torch::kInt64)
          .clone();
  return batch;
}

// The description of a saved model beside its weights.
nlohmann::json ModelJson(const ModelConfig& config,
                         const std::vector<SceneTrainingData>& scenes) {
  nlohmann::json j;
  j["config"] = predictor::ModelConfigToJson(config);
  j["scenes"] = nlohmann::json::array();
  for (const SceneTrainingData& s : scenes) {
    nlohmann::json scene = {{"name", s.name},
                            {"height", s.height},
                            {"width", s.width},
                            {"scale", s.scale}};
    // Pixels (x = column, y = row, 1) -> world metres, row-major.
    if (s.world_from_pixel) scene["world_from_pixel"] = *s.world_from_pixel;
    j["scenes"].push_back(std::move(scene));
  }
  return j;
}

struct SavedScene {
  std::string name;
  predictor::MapSize size;
  double scale = 1;
};

absl::StatusOr<std::pair<ModelConfig, std::vector<SavedScene>>> ReadModelJson(
    const std::string& model_dir) {
  const std::string path = model_dir + "/model.json";
  ASSIGN_OR_RETURN(const std::string text, ReadFileToString(path));
  const nlohmann::json j =
      nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.contains("config") || !j.contains("scenes")) {
    return absl::DataLossError(absl::StrCat(path, ": not a model description"));
  }
  ASSIGN_OR_RETURN(ModelConfig config,
                   predictor::ModelConfigFromJson(j["config"]));
  std::vector<SavedScene> scenes;
  for (const auto& s : j["scenes"]) {
    scenes.push_back(
        {s.value("name", ""),
         {s.value("height", int64_t{0}), s.value("width", int64_t{0})},
         s.value("scale", 1.0)});
  }
  return std::make_pair(config, scenes);
}

// Returns a seed derived from (a, b) (splitmix64 of their combination).
uint64_t MixSeed(uint64_t a, uint64_t b) {
  uint64_t z = a * 0x9e3779b97f4a7c15ULL + b + 0x632be59bd9b4e019ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// Per scene, the sums of the single-sample errors (pixels) over the agents
// of one split, averaged over `samples` independent draws (the expected
// single-sample error; more draws only lower the estimate's noise), and of
// the per-agent minimum over the same draws (best-of-`samples`): rows ADE
// sum (over agents and steps), FDE sum, agents, min ADE sum, min FDE sum.
// [5, scenes] float64; scenes with evaluate[s] false stay 0. Each scene's
// noise comes from (seed, scene), so which rank evaluates it does not matter.
absl::StatusOr<torch::Tensor> ValidationSums(
    DeepContextModel& model, const std::vector<SceneTrainingData>& scenes,
    const std::vector<double>& scales, Split split, uint64_t seed,
    const std::vector<bool>& evaluate, int samples) {
  const ModelConfig& config = model.config();
  torch::Tensor sums =
      torch::zeros({5, static_cast<int64_t>(scenes.size())}, torch::kFloat64);
  for (size_t s = 0; s < scenes.size(); ++s) {
    if (!evaluate[s]) continue;
    at::Generator generator = at::detail::createCPUGenerator(MixSeed(seed, s));
    const auto& windows = scenes[s].windows[static_cast<int>(split)];
    double ade_sum = 0, fde_sum = 0, min_ade_sum = 0, min_fde_sum = 0;
    int64_t agents = 0;
    for (size_t start = 0; start < windows.size(); start += 256) {
      std::vector<WindowRef> refs;
      for (size_t i = start; i < std::min(windows.size(), start + 256); ++i) {
        refs.push_back({&windows[i], static_cast<int64_t>(s)});
      }
      const TrajectoryBatch batch =
          BuildBatch(refs, scales, config.obs_len, config.pred_len,
                     /*observed_only=*/false);
      auto pred = model.Predict(batch, samples, generator);
      if (!pred.ok()) return pred.status();
      const torch::Tensor dist =
          (*pred - batch.pred_abs.unsqueeze(0)).norm(2, -1);  // [K, P, B]
      const torch::Tensor ade = dist.mean(1);                 // [K, B]
      const torch::Tensor fde = dist.select(1, config.pred_len - 1);
      ade_sum += dist.sum().item<double>() / samples;
      fde_sum += fde.sum().item<double>() / samples;
      min_ade_sum +=
          std::get<0>(ade.min(0)).sum().item<double>() * config.pred_len;
      min_fde_sum += std::get<0>(fde.min(0)).sum().item<double>();
      agents += batch.num_agents();
    }
    sums[0][s] = ade_sum;
    sums[1][s] = fde_sum;
    sums[2][s] = static_cast<double>(agents);
    sums[3][s] = min_ade_sum;
    sums[4][s] = min_fde_sum;
  }
  return sums;
}

// Per scene the (ADE, FDE) of ValidationSums' output: the single-sample
// rows (best_of false) or the best-of-K rows.
std::vector<std::pair<double, double>> ErrorsFromSums(const torch::Tensor& sums,
                                                      int pred_len,
                                                      bool best_of = false) {
  const int64_t r = best_of ? 3 : 0;
  std::vector<std::pair<double, double>> errors;
  for (int64_t s = 0; s < sums.size(1); ++s) {
    const double agents = sums[2][s].item<double>();
    errors.push_back(
        {agents > 0 ? sums[r][s].item<double>() / (agents * pred_len) : NAN,
         agents > 0 ? sums[r + 1][s].item<double>() / agents : NAN});
  }
  return errors;
}

// The generator noise of pass `pass` of batch `b` (pass 0: the D step, 1..k:
// the G step's samples): drawn for the whole global batch `refs` from
// (epoch_seed, b, pass), then restricted to the windows with take[w], so a
// window gets the same z whichever rank trains it. Undefined without noise.
torch::Tensor BatchNoise(const ModelConfig& config, uint64_t epoch_seed,
                         size_t b, int pass, const std::vector<WindowRef>& refs,
                         const std::vector<bool>& take) {
  if (config.noise_dim == 0) return {};
  std::vector<int64_t> rows;
  int64_t agents = 0;
  for (size_t w = 0; w < refs.size(); ++w) {
    const int64_t n = static_cast<int64_t>(refs[w].window->agents.size());
    if (take[w]) {
      if (config.noise_mix == predictor::NoiseMix::kGlobal) {
        rows.push_back(static_cast<int64_t>(w));
      } else {
        for (int64_t i = 0; i < n; ++i) rows.push_back(agents + i);
      }
    }
    agents += n;
  }
  // SampleNoise only reads the global batch's window and agent counts.
  TrajectoryBatch shape;
  shape.obs_abs = torch::empty({0, agents, 2});
  shape.seq_start_end =
      torch::empty({static_cast<int64_t>(refs.size()), 2}, torch::kInt64);
  at::Generator generator = at::detail::createCPUGenerator(
      MixSeed(MixSeed(epoch_seed, b), static_cast<uint64_t>(pass)));
  const torch::Tensor all = predictor::SampleNoise(config, shape, generator);
  return all.index_select(
      0, torch::tensor(rows, torch::TensorOptions().dtype(torch::kInt64)));
}

// The patch jitter of batch `b` ([O, B, 2] pixels, N(0, patch_jitter_px^2)):
// like BatchNoise drawn for the whole global batch from (epoch_seed, b) and
// restricted to this rank's agents. Undefined when off or without maps.
torch::Tensor BatchPatchJitter(const ModelConfig& config, uint64_t epoch_seed,
                               size_t b, const std::vector<WindowRef>& refs,
                               const std::vector<bool>& take) {
  if (!config.use_maps || config.patch_jitter_px <= 0) return {};
  std::vector<int64_t> rows;
  int64_t agents = 0;
  for (size_t w = 0; w < refs.size(); ++w) {
    const int64_t n = static_cast<int64_t>(refs[w].window->agents.size());
    for (int64_t i = 0; i < n && take[w]; ++i) rows.push_back(agents + i);
    agents += n;
  }
  constexpr uint64_t kJitterPass = 0x7177e5ULL;  // not a noise pass index
  at::Generator generator = at::detail::createCPUGenerator(
      MixSeed(MixSeed(epoch_seed, b), kJitterPass));
  const torch::Tensor all =
      torch::randn({config.obs_len, agents, 2}, generator) *
      config.patch_jitter_px;
  return all.index_select(
      1, torch::tensor(rows, torch::TensorOptions().dtype(torch::kInt64)));
}

// The exponential moving average of a set of parameters (TrainOptions::
// ema_decay), and swapping it in for validation and saving.
class WeightAverage {
 public:
  WeightAverage(std::vector<torch::Tensor> params, double decay)
      : params_(std::move(params)), decay_(decay) {
    torch::NoGradGuard no_grad;
    for (const torch::Tensor& p : params_)
      average_.push_back(p.detach().clone());
  }
  // After an optimiser step.
  void Update() {
    torch::NoGradGuard no_grad;
    ++updates_;
    const double d = std::min(
        decay_, (1.0 + updates_) / (10.0 + static_cast<double>(updates_)));
    for (size_t i = 0; i < params_.size(); ++i)
      average_[i].mul_(d).add_(params_[i].detach(), 1.0 - d);
  }
  // Exchanges the model's weights with the average (twice = unchanged).
  void Swap() {
    torch::NoGradGuard no_grad;
    for (size_t i = 0; i < params_.size(); ++i) {
      torch::Tensor raw = params_[i].detach().clone();
      params_[i].detach().copy_(average_[i]);
      average_[i].copy_(raw);
    }
  }
  absl::Status Save(const std::string& path) const {
    std::vector<torch::Tensor> state = average_;
    state.push_back(torch::tensor({updates_}, torch::kLong));
    return predictor::SaveToFile(
        path, [&](std::ostream& out) { torch::save(state, out); });
  }
  absl::Status Load(const std::string& path) {
    RETURN_IF_ERROR(predictor::CheckTorchArchive(path));
    std::vector<torch::Tensor> state;
    torch::load(state, path);
    if (state.size() != average_.size() + 1) {
      return absl::DataLossError(
          absl::StrCat(path, ": ", state.size() - 1,
                       " averaged tensors, the model has ", average_.size()));
    }
    for (size_t i = 0; i < average_.size(); ++i) {
      if (state[i].sizes() != average_[i].sizes()) {
        return absl::DataLossError(absl::StrCat(path, ": averaged tensor ", i,
                                                " has the wrong shape"));
      }
      average_[i] = state[i];
    }
    updates_ = state.back().item<int64_t>();
    return absl::OkStatus();
  }

 private:
  std::vector<torch::Tensor> params_;
  std::vector<torch::Tensor> average_;
  const double decay_;
  int64_t updates_ = 0;
};

nlohmann::json HistoryJson(const std::vector<EpochStats>& history) {
  nlohmann::json j = nlohmann::json::array();
  for (const EpochStats& e : history) {
    j.push_back({{"epoch", e.epoch},
                 {"d_loss", e.d_loss},
                 {"g_total", e.g_total},
                 {"g_score", e.g_score},
                 {"g_traj", e.g_traj},
                 {"image", e.image},
                 {"labels", e.labels},
                 {"sparsity", e.sparsity},
                 {"off_walkable", e.off_walkable},
                 {"val_ade", e.val_ade},
                 {"val_fde", e.val_fde},
                 {"val_min_ade", e.val_min_ade},
                 {"val_min_fde", e.val_min_fde},
                 {"seconds", e.seconds},
                 {"windows", e.windows}});
  }
  return j;
}

std::vector<EpochStats> HistoryFromJson(const nlohmann::json& j) {
  std::vector<EpochStats> history;
  for (const auto& e : j) {
    EpochStats s;
    s.epoch = e.value("epoch", 0);
    s.d_loss = e.value("d_loss", 0.0);
    s.g_total = e.value("g_total", 0.0);
    s.g_score = e.value("g_score", 0.0);
    s.g_traj = e.value("g_traj", 0.0);
    s.image = e.value("image", 0.0);
    s.labels = e.value("labels", 0.0);
    s.sparsity = e.value("sparsity", 0.0);
    s.off_walkable = e.value("off_walkable", 0.0);
    s.val_ade = e.value("val_ade", 0.0);
    s.val_fde = e.value("val_fde", 0.0);
    s.val_min_ade = e.value("val_min_ade", 0.0);
    s.val_min_fde = e.value("val_min_fde", 0.0);
    s.seconds = e.value("seconds", 0.0);
    s.windows = e.value("windows", int64_t{0});
    history.push_back(s);
  }
  return history;
}

absl::Status WriteLossCurves(const std::string& path, const std::string& title,
                             const std::vector<EpochStats>& history,
                             bool maps) {
  std::vector<Series> series = {{"val ADE (px)", {}},
                                {"val FDE (px)", {}},
                                {"L_traj", {}},
                                {"L_score (G)", {}},
                                {"D loss", {}}};
  const bool best_of =
      std::any_of(history.begin(), history.end(),
                  [](const EpochStats& e) { return e.val_min_ade > 0; });
  if (best_of) {
    series.push_back({"val best-of-K ADE (px)", {}});
    series.push_back({"val best-of-K FDE (px)", {}});
  }
  if (maps) {
    series.push_back({"L_image", {}});
    series.push_back({"L_labels", {}});
    series.push_back({"L_sparsity", {}});
  }
  for (const EpochStats& e : history) {
    series[0].values.push_back(e.val_ade);
    series[1].values.push_back(e.val_fde);
    series[2].values.push_back(e.g_traj);
    series[3].values.push_back(e.g_score);
    series[4].values.push_back(e.d_loss);
    size_t next = 5;
    if (best_of) {
      series[next++].values.push_back(e.val_min_ade);
      series[next++].values.push_back(e.val_min_fde);
    }
    if (maps) {
      series[next++].values.push_back(e.image);
      series[next++].values.push_back(e.labels);
      series[next++].values.push_back(e.sparsity);
    }
  }
  return WriteLinePlots(path, title, series);
}

void ShowProgress(const TrainOptions& options, int epoch, size_t done,
                  size_t total, double d_loss, double g_loss,
                  Clock::time_point start) {
  if (!options.progress || !::isatty(2)) return;
  constexpr int kWidth = 30;
  const int filled =
      static_cast<int>(kWidth * done / std::max<size_t>(total, 1));
  std::fprintf(stderr,
               "\r[%s] epoch %d/%d [%s%s] %zu/%zu  D %.3f  G %.3f  %.0fs ",
               options.run_name.c_str(), epoch, options.epochs,
               std::string(filled, '#').c_str(),
               std::string(kWidth - filled, '.').c_str(), done, total, d_loss,
               g_loss, SecondsSince(start));
  if (done == total) std::fputs("\r\x1b[K", stderr);
  std::fflush(stderr);
}

absl::StatusOr<TrainResult> TrainImpl(
    const std::vector<SceneTrainingData>& scenes, const TrainOptions& options) {
  const auto start = Clock::now();
  const ModelConfig& config = options.model;
  RETURN_IF_ERROR(predictor::ValidateModelConfig(config));
  // Selection by best-of-K validation (TrainOptions::select_best_of).
  const int best_of_k = options.select_best_of >= 0
                            ? options.select_best_of
                            : (config.best_k > 1 ? config.best_k : 0);
  if (options.out_dir.empty())
    return absl::InvalidArgumentError("out_dir is required");
  if (options.epochs < 1 || options.batch_size < 1) {
    return absl::InvalidArgumentError("epochs and batch_size must be >= 1");
  }
  // Data-parallel group (docs/training.md, "Several processes"): rank r owns
  // the scenes SceneOwner(s) == r, trains on their windows only and updates
  // only their maps.
  const DistributedOptions& dist = options.distributed;
  std::unique_ptr<Communicator> comm;
  if (dist.world_size > 1) {
    RETURN_IF_ERROR(
        CheckWorldSize(dist.world_size, static_cast<int64_t>(scenes.size())));
    ASSIGN_OR_RETURN(comm, Communicator::Create(dist));
    spdlog::info("[{}] rank {} of {} joined at {}", options.run_name, dist.rank,
                 dist.world_size, dist.address);
  }
  const int world_size = comm != nullptr ? comm->world_size() : 1;
  const int rank = comm != nullptr ? comm->rank() : 0;
  const bool leader = rank == 0;
  std::vector<bool> owned(scenes.size());
  for (size_t s = 0; s < scenes.size(); ++s) {
    owned[s] = SceneOwner(static_cast<int64_t>(s), world_size) == rank;
  }
  at::set_num_threads(std::max(1, options.threads));
  torch::manual_seed(options.seed);

  std::vector<predictor::MapSize> sizes;
  std::vector<double> scales;
  std::vector<WindowRef> train;
  for (size_t s = 0; s < scenes.size(); ++s) {
    sizes.push_back({scenes[s].height, scenes[s].width});
    scales.push_back(scenes[s].scale);
    for (const Window& w : scenes[s].windows[static_cast<int>(Split::kTrain)]) {
      train.push_back({&w, static_cast<int64_t>(s)});
    }
  }
  if (train.empty())
    return absl::FailedPreconditionError("no training windows");
  ASSIGN_OR_RETURN(std::unique_ptr<DeepContextModel> model,
                   DeepContextModel::Create(config, sizes));

  // Auxiliary inputs: the reference images and labels as tensors.
  std::vector<predictor::SceneAuxInputs> aux(scenes.size());
  for (size_t s = 0; s < scenes.size(); ++s) {
    aux[s].scene = static_cast<int64_t>(s);
    aux[s].image = torch::from_blob(const_cast<float*>(scenes[s].image.data()),
                                    {3, scenes[s].height, scenes[s].width})
                       .clone();
    if (config.use_labels) {
      aux[s].labels =
          torch::from_blob(const_cast<float*>(scenes[s].labels.data()),
                           {2, scenes[s].height, scenes[s].width})
              .clone();
    }
  }

  // The off-walkable loss's penalty images, from the same label layers.
  std::vector<torch::Tensor> off_walkable(scenes.size());
  if (config.w_off_walkable > 0) {
    for (size_t s = 0; s < scenes.size(); ++s) {
      const int h = scenes[s].height, w = scenes[s].width;
      if (scenes[s].labels.size() != static_cast<size_t>(2) * h * w) continue;
      float* labels = const_cast<float*>(scenes[s].labels.data());
      cv::Mat density = maps::OffWalkableDensity(
          cv::Mat(h, w, CV_32F, labels),
          cv::Mat(h, w, CV_32F, labels + static_cast<size_t>(h) * w),
          config.off_walkable_sigma_px);
      off_walkable[s] = torch::from_blob(density.ptr<float>(), {h, w}).clone();
    }
  }

  std::unique_ptr<torch::optim::Adam> g_opt = MakeGeneratorOptimizer(
      *model, options.g_learning_rate, options.map_learning_rate_scale,
      options.map_weight_decay);
  torch::optim::Adam d_opt(model->discriminator_parameters(),
                           torch::optim::AdamOptions(options.d_learning_rate));
  if (options.ema_decay < 0 || options.ema_decay >= 1) {
    return absl::InvalidArgumentError("ema_decay must be in [0, 1)");
  }
  if (options.ema_decay > 0 && dist.world_size > 1) {
    return absl::InvalidArgumentError(
        "ema_decay needs a single process (world_size 1)");
  }
  std::unique_ptr<WeightAverage> average;
  if (options.ema_decay > 0) {
    average = std::make_unique<WeightAverage>(model->generator_parameters(),
                                              options.ema_decay);
  }

  const std::string state_dir = options.out_dir + "/state";
  const std::string best_dir = options.out_dir + "/best";
  if (leader) RETURN_IF_ERROR(MakeDirectories(state_dir));
  TrainResult result;
  result.best_dir = best_dir;
  int first_epoch = 1;
  if (options.resume && std::filesystem::exists(state_dir + "/state.json")) {
    ASSIGN_OR_RETURN(const std::string text,
                     ReadFileToString(state_dir + "/state.json"));
    const nlohmann::json state = nlohmann::json::parse(text);
    RETURN_IF_ERROR(model->Load(state_dir + "/model"));
    RETURN_IF_ERROR(predictor::CheckTorchArchive(state_dir + "/g_opt.pt"));
    RETURN_IF_ERROR(predictor::CheckTorchArchive(state_dir + "/d_opt.pt"));
    torch::load(*g_opt, state_dir + "/g_opt.pt");
    torch::load(d_opt, state_dir + "/d_opt.pt");
    if (average != nullptr) {
      if (!std::filesystem::exists(state_dir + "/ema.pt")) {
        return absl::FailedPreconditionError(
            "the saved state has no weight average (ema.pt): it was trained "
            "without --ema-decay");
      }
      RETURN_IF_ERROR(average->Load(state_dir + "/ema.pt"));
    }
    result.history = HistoryFromJson(state["history"]);
    result.best_epoch = state.value("best_epoch", -1);
    result.best_val_ade = state.value("best_val_ade", 0.0);
    result.best_val_fde = state.value("best_val_fde", 0.0);
    result.best_val_min_ade = state.value("best_val_min_ade", 0.0);
    result.best_val_min_fde = state.value("best_val_min_fde", 0.0);
    first_epoch = state.value("epoch", 0) + 1;
    spdlog::info(
        "[{}] resuming after epoch {} (best val ADE {:.2f} at epoch {})",
        options.run_name, first_epoch - 1, result.best_val_ade,
        result.best_epoch);
  }
  // Every rank starts from rank 0's weights (and a resumed group checks
  // that all ranks resumed from the same epoch).
  if (comm != nullptr) {
    BroadcastModel(*model, *comm);
    torch::Tensor epochs = torch::zeros({world_size}, torch::kFloat64);
    epochs[rank] = first_epoch;
    comm->AllReduceSum({epochs});
    if (!torch::equal(epochs, torch::full_like(epochs, first_epoch))) {
      return absl::FailedPreconditionError(
          "the ranks found different training states in out_dir/state: give "
          "every host the same copy (or none) before --resume");
    }
  }

  const std::string model_json = ModelJson(config, scenes).dump(2) + "\n";
  TrainOptions shown = options;
  shown.progress = options.progress && leader;
  for (int epoch = first_epoch; epoch <= options.epochs; ++epoch) {
    // Every rank holds the same history, so all stop after the same epoch.
    if (options.patience > 0 && result.best_epoch > 0 &&
        epoch - 1 - result.best_epoch >= options.patience) {
      result.patience_stopped = true;
      spdlog::info(
          "[{}] no validation improvement for {} epochs after epoch "
          "{}: stopping",
          options.run_name, options.patience, result.best_epoch);
      break;
    }
    const auto epoch_start = Clock::now();
    // Everything random in an epoch derives from (seed, epoch), so a resumed
    // run draws what the uninterrupted one would have; the noise of a batch
    // from (seed, epoch, batch, pass), so every world size draws the same.
    const uint64_t epoch_seed =
        options.seed * 1000003ULL + static_cast<uint64_t>(epoch);
    torch::manual_seed(epoch_seed);
    at::Generator aux_generator =
        at::detail::createCPUGenerator(epoch_seed ^ 0x5eedULL);
    Rng rng(epoch_seed);
    std::vector<WindowRef> order = train;
    for (size_t i = order.size(); i > 1; --i)
      std::swap(order[i - 1], order[rng.UniformInt(i)]);
    if (options.windows_per_epoch > 0 &&
        static_cast<int64_t>(order.size()) > options.windows_per_epoch) {
      order.resize(static_cast<size_t>(options.windows_per_epoch));
    }

    model->train(true);
    EpochStats stats;
    stats.epoch = epoch;
    const size_t num_batches =
        (order.size() + options.batch_size - 1) / options.batch_size;
    for (size_t b = 0; b < num_batches; ++b) {
      // The global batch (what a single process trains on) and this rank's
      // part of it: the windows of its scenes, in order.
      const std::vector<WindowRef> refs(
          order.begin() + b * options.batch_size,
          order.begin() + std::min(order.size(), (b + 1) * options.batch_size));
      std::vector<bool> take(refs.size());
      std::vector<WindowRef> mine;
      int64_t agents = 0, my_agents = 0;
      for (size_t w = 0; w < refs.size(); ++w) {
        const int64_t n = static_cast<int64_t>(refs[w].window->agents.size());
        agents += n;
        take[w] = owned[refs[w].scene];
        if (take[w]) {
          mine.push_back(refs[w]);
          my_agents += n;
        }
      }
      StepOptions step;
      step.off_walkable = &off_walkable;
      TrajectoryBatch batch;
      if (!mine.empty()) {
        batch = BuildBatch(mine, scales, config.obs_len, config.pred_len,
                           /*observed_only=*/false);
        batch.patch_offset =
            BatchPatchJitter(config, epoch_seed, b, refs, take);
        step.d_noise = BatchNoise(config, epoch_seed, b, 0, refs, take);
        for (int k = 0; k < config.best_k; ++k) {
          step.g_noise.push_back(
              BatchNoise(config, epoch_seed, b, k + 1, refs, take));
        }
      }
      ParallelStep parallel;
      if (comm != nullptr) {
        parallel.comm = comm.get();
        parallel.share =
            static_cast<double>(my_agents) / static_cast<double>(agents);
        step.parallel = &parallel;
      }
      const StepLosses losses =
          TrainStep(*model, batch, aux, aux_generator, *g_opt, d_opt,
                    options.g_clip, options.d_clip, step);
      if (average != nullptr) average->Update();
      stats.d_loss += losses.d_loss;
      stats.g_total += losses.g_total;
      stats.g_score += losses.g_score;
      stats.g_traj += losses.g_traj;
      stats.image += losses.image;
      stats.labels += losses.labels;
      stats.sparsity += losses.sparsity;
      stats.off_walkable += losses.off_walkable;
      stats.windows += static_cast<int64_t>(refs.size());
      ShowProgress(shown, epoch, b + 1, num_batches, stats.d_loss / (b + 1),
                   stats.g_total / (b + 1), epoch_start);
    }
    for (double* v :
         {&stats.d_loss, &stats.g_total, &stats.g_score, &stats.g_traj,
          &stats.image, &stats.labels, &stats.sparsity, &stats.off_walkable}) {
      *v /= static_cast<double>(num_batches);
    }
    if (comm != nullptr) {
      // Complete maps (and their Adam state) everywhere, so rank 0 saves the
      // whole model; and a check that the replicated networks did not drift.
      SyncMapsFromOwners(*model, *g_opt, *comm);
      if (!NetworksAgree(*model, *comm)) {
        spdlog::warn(
            "[{}] epoch {}: the ranks' networks differ; taking rank "
            "0's",
            options.run_name, epoch);
        BroadcastNetworks(*model, *comm);
      }
    }

    model->train(false);
    // Validate and save the averaged weights; the raw ones go on training.
    if (average != nullptr) average->Swap();
    ASSIGN_OR_RETURN(
        torch::Tensor val_sums,
        ValidationSums(*model, scenes, scales, Split::kVal, options.seed, owned,
                       std::max(options.val_samples, best_of_k)));
    if (comm != nullptr) comm->AllReduceSum({val_sums});
    const auto val = ErrorsFromSums(val_sums, config.pred_len);
    for (const auto& [ade, fde] : val) {
      stats.val_ade += ade / static_cast<double>(val.size());
      stats.val_fde += fde / static_cast<double>(val.size());
    }
    const bool select_best_of = best_of_k > 1;
    if (select_best_of) {
      const auto val_min =
          ErrorsFromSums(val_sums, config.pred_len, /*best_of=*/true);
      for (const auto& [ade, fde] : val_min) {
        stats.val_min_ade += ade / static_cast<double>(val_min.size());
        stats.val_min_fde += fde / static_cast<double>(val_min.size());
      }
    }
    stats.seconds = SecondsSince(epoch_start);
    result.history.push_back(stats);
    const bool improved =
        result.best_epoch < 0 ||
        (select_best_of ? stats.val_min_ade < result.best_val_min_ade
                        : stats.val_ade < result.best_val_ade);
    if (improved) {
      result.best_epoch = epoch;
      result.best_val_ade = stats.val_ade;
      result.best_val_fde = stats.val_fde;
      result.best_val_min_ade = stats.val_min_ade;
      result.best_val_min_fde = stats.val_min_fde;
      if (leader) {
        RETURN_IF_ERROR(model->Save(best_dir));
        RETURN_IF_ERROR(
            WriteFileAtomically(best_dir + "/model.json", model_json));
      }
    }
    if (average != nullptr) average->Swap();
    spdlog::info(
        "[{}] epoch {}/{} {:.1f}s  D {:.3f}  G {:.3f} (score {:.3f} traj "
        "{:.1f} img {:.3f} lab "
        "{:.3f} sp {:.4f}{})  val ADE/FDE {:.2f}/{:.2f} px{}{}",
        options.run_name, epoch, options.epochs, stats.seconds, stats.d_loss,
        stats.g_total, stats.g_score, stats.g_traj, stats.image, stats.labels,
        stats.sparsity,
        config.w_off_walkable > 0
            ? absl::StrFormat(" walk %.4f", stats.off_walkable)
            : std::string(),
        stats.val_ade, stats.val_fde,
        select_best_of ? absl::StrFormat("  best-of-%d %.2f/%.2f px", best_of_k,
                                         stats.val_min_ade, stats.val_min_fde)
                       : std::string(),
        improved ? "  *best*" : "");

    // Resumable state after every epoch.
    if (leader) {
      RETURN_IF_ERROR(model->Save(state_dir + "/model"));
      RETURN_IF_ERROR(predictor::SaveToFile(
          state_dir + "/g_opt.pt",
          [&](std::ostream& out) { torch::save(*g_opt, out); }));
      RETURN_IF_ERROR(predictor::SaveToFile(
          state_dir + "/d_opt.pt",
          [&](std::ostream& out) { torch::save(d_opt, out); }));
      if (average != nullptr)
        RETURN_IF_ERROR(average->Save(state_dir + "/ema.pt"));
      const nlohmann::json state = {
          {"epoch", epoch},
          {"best_epoch", result.best_epoch},
          {"best_val_ade", result.best_val_ade},
          {"best_val_fde", result.best_val_fde},
          {"best_val_min_ade", result.best_val_min_ade},
          {"best_val_min_fde", result.best_val_min_fde},
          {"history", HistoryJson(result.history)}};
      RETURN_IF_ERROR(
          WriteFileAtomically(state_dir + "/state.json", state.dump(1)));
    }
    // Rank 0's clock decides, so all ranks stop after the same epoch.
    torch::Tensor stop = torch::zeros({1}, torch::kFloat64);
    if (leader && options.time_limit_seconds > 0 &&
        SecondsSince(start) > options.time_limit_seconds &&
        epoch < options.epochs) {
      stop[0] = 1;
    }
    if (comm != nullptr) comm->AllReduceSum({stop});
    if (stop.item<double>() > 0) {
      result.stopped_early = true;
      spdlog::warn("[{}] time limit of {:.0f}s reached after epoch {}",
                   options.run_name, options.time_limit_seconds, epoch);
      break;
    }
  }
  result.seconds = SecondsSince(start);
  if (leader) {
    RETURN_IF_ERROR(
        WriteFileAtomically(options.out_dir + "/history.json",
                            HistoryJson(result.history).dump(1) + "\n"));
    RETURN_IF_ERROR(
        WriteLossCurves(options.out_dir + "/loss_curves.png",
                        absl::StrCat(options.run_name, ": losses per epoch"),
                        result.history, config.use_maps));
  }
  // Rank 0's store must outlive every peer's last collective.
  if (comm != nullptr) comm->Barrier();
  // A resumed run's history holds the earlier processes' epochs too.
  double epoch_seconds = 0;
  for (const EpochStats& e : result.history) epoch_seconds += e.seconds;
  spdlog::info(
      "[{}] done: {} epochs in {:.0f}s of training ({:.0f}s in this process); "
      "best val ADE/FDE {:.2f}/{:.2f} px{} at epoch {}",
      options.run_name, result.history.size(), epoch_seconds, result.seconds,
      result.best_val_ade, result.best_val_fde,
      best_of_k > 1
          ? absl::StrFormat(" (best-of-%d %.2f/%.2f, selected on)", best_of_k,
                            result.best_val_min_ade, result.best_val_min_fde)
          : std::string(),
      result.best_epoch);
  return result;
}

// The learned model as a WindowPredictor.
class LearnedPredictor final : public WindowPredictor {
 public:
  LearnedPredictor(std::string name, std::unique_ptr<DeepContextModel> model,
                   std::vector<SavedScene> scenes, uint64_t seed,
                   SampleSelection selection)
      : name_(std::move(name)),
        model_(std::move(model)),
        scenes_(std::move(scenes)),
        selection_(std::move(selection)),
        generator_(at::detail::createCPUGenerator(seed)) {
    for (const SavedScene& s : scenes_) scales_.push_back(s.scale);
  }
  std::string name() const override { return name_; }

  absl::StatusOr<std::vector<std::vector<predictor::Trajectory>>> Predict(
      const SceneData& scene, const std::vector<std::vector<Point2>>& observed,
      int pred_len, int num_samples) override {
    int64_t index = -1;
    for (size_t i = 0; i < scenes_.size(); ++i) {
      if (scenes_[i].name == scene.spec.name) index = static_cast<int64_t>(i);
    }
    if (index < 0) {
      return absl::NotFoundError(absl::StrCat("model '", name_,
                                              "' was not trained on scene '",
                                              scene.spec.name, "'"));
    }
    const ModelConfig& config = model_->config();
    if (pred_len != config.pred_len) {
      return absl::InvalidArgumentError(absl::StrCat(
          "model predicts ", config.pred_len, " steps, asked for ", pred_len));
    }
    const bool select = selection_.ground != SampleSelection::Ground::kNone &&
                        selection_.candidates > num_samples;
    const int draws = select ? selection_.candidates : num_samples;
    ASSIGN_OR_RETURN(Samples samples, Draw(index, observed, draws));
    if (!select) return samples;
    ASSIGN_OR_RETURN(const predictor::GroundImage* ground,
                     GroundOf(scene, index));
    return predictor::SelectEachAgentOnGround(
        *ground, std::move(samples), num_samples, config.mode_first_sample);
  }

 private:
  using Samples = std::vector<std::vector<predictor::Trajectory>>;

  // Draws `draws` samples of every agent of one window of scene `index`.
  absl::StatusOr<Samples> Draw(int64_t index,
                               const std::vector<std::vector<Point2>>& observed,
                               int draws) {
    const ModelConfig& config = model_->config();
    return TorchCall("predict", [&]() -> absl::StatusOr<Samples> {
      Window window;
      for (const auto& obs : observed) {
        AgentWindow a;
        a.pixel = obs;
        a.pixel.resize(config.obs_len + config.pred_len, obs.back());
        window.agents.push_back(std::move(a));
      }
      const TrajectoryBatch batch =
          BuildBatch({{&window, index}}, scales_, config.obs_len,
                     config.pred_len, /*observed_only=*/true);
      ASSIGN_OR_RETURN(const torch::Tensor pred,
                       model_->Predict(batch, draws, generator_));
      const auto acc = pred.accessor<float, 4>();  // [K, P, B, 2]
      Samples samples(draws);
      for (int k = 0; k < draws; ++k) {
        for (int64_t b = 0; b < batch.num_agents(); ++b) {
          predictor::Trajectory t(config.pred_len);
          for (int p = 0; p < config.pred_len; ++p)
            t[p] = {acc[k][p][b][0], acc[k][p][b][1]};
          samples[k].push_back(std::move(t));
        }
      }
      return samples;
    });
  }

  // Returns the scene's ground image for SelectOnGround (non-zero = not
  // walkable), built on first use.
  absl::StatusOr<const predictor::GroundImage*> GroundOf(const SceneData& scene,
                                                         int64_t index) {
    auto it = grounds_.find(index);
    if (it != grounds_.end()) return &it->second;
    predictor::GroundImage ground;
    if (selection_.ground == SampleSelection::Ground::kMap) {
      RETURN_IF_ERROR(TorchCall("decoding the map", [&]() -> absl::Status {
        c10::InferenceMode guard;
        ground = predictor::DecodeWalkableGround(
            *model_->auxiliary()->decoder_s(), model_->maps()->map(index));
        return absl::OkStatus();
      }));
    } else {
      ASSIGN_OR_RETURN(const maps::LabelSpec spec,
                       maps::ParseLabelSpec(scene.spec.labels));
      ASSIGN_OR_RETURN(
          const maps::LabelLayers layers,
          maps::BuildLabels(spec, selection_.data_root,
                            cv::Size(scene.image_width, scene.image_height),
                            selection_.labels));
      ground.height = layers.walkable.rows;
      ground.width = layers.walkable.cols;
      ground.off.resize(static_cast<size_t>(ground.height) * ground.width);
      for (int r = 0; r < ground.height; ++r) {
        const int8_t* row = layers.walkable.ptr<int8_t>(r);
        for (int c = 0; c < ground.width; ++c)
          ground.off[static_cast<size_t>(r) * ground.width + c] =
              row[c] < 0 ? 1 : 0;
      }
    }
    return &grounds_.emplace(index, std::move(ground)).first->second;
  }

  const std::string name_;
  std::unique_ptr<DeepContextModel> model_;
  const std::vector<SavedScene> scenes_;
  const SampleSelection selection_;
  std::vector<double> scales_;
  at::Generator generator_;
  std::map<int64_t, predictor::GroundImage> grounds_;
};

// Returns an 8-bit BGR picture of decoded label scores [2, H, W]: walkable
// left, obstacle right; positive scores green, negative red (as the labels).
cv::Mat LabelScoresImage(const torch::Tensor& scores) {
  const int64_t h = scores.size(1), w = scores.size(2);
  cv::Mat image(static_cast<int>(h), static_cast<int>(2 * w + 4), CV_8UC3,
                cv::Scalar(255, 255, 255));
  const auto acc = scores.accessor<float, 3>();
  for (int t = 0; t < 2; ++t) {
    for (int64_t r = 0; r < h; ++r) {
      for (int64_t c = 0; c < w; ++c) {
        const float v = std::clamp(acc[t][r][c], -1.0f, 1.0f);
        const uint8_t g = static_cast<uint8_t>(255 * std::max(v, 0.0f));
        const uint8_t red = static_cast<uint8_t>(255 * std::max(-v, 0.0f));
        image.at<cv::Vec3b>(static_cast<int>(r),
                            static_cast<int>(c + t * (w + 4))) =
            cv::Vec3b(0, g, red);
      }
    }
  }
  return image;
}

// Returns the decoded reference image [3, H, W] in [0, 1] as 8-bit BGR.
cv::Mat DecodedImage(const torch::Tensor& rgb) {
  const torch::Tensor bgr = rgb.clamp(0, 1)
                                .mul(255)
                                .to(torch::kUInt8)
                                .flip(0)
                                .permute({1, 2, 0})
                                .contiguous();
  return cv::Mat(static_cast<int>(bgr.size(0)), static_cast<int>(bgr.size(1)),
                 CV_8UC3, bgr.data_ptr<uint8_t>())
      .clone();
}

absl::Status RenderLearnedMapsImpl(const std::string& model_dir,
                                   const std::string& out_dir) {
  ASSIGN_OR_RETURN(auto description, ReadModelJson(model_dir));
  const ModelConfig& config = description.first;
  if (!config.use_maps) return absl::OkStatus();
  std::vector<predictor::MapSize> sizes;
  for (const SavedScene& s : description.second) sizes.push_back(s.size);
  ASSIGN_OR_RETURN(std::unique_ptr<DeepContextModel> model,
                   DeepContextModel::Create(config, sizes));
  RETURN_IF_ERROR(model->Load(model_dir));
  model->train(false);
  RETURN_IF_ERROR(MakeDirectories(out_dir));
  c10::InferenceMode guard;
  for (size_t i = 0; i < description.second.size(); ++i) {
    const std::string& name = description.second[i].name;
    const torch::Tensor map =
        model->maps()->map(static_cast<int64_t>(i)).contiguous();
    const std::vector<float> values(map.data_ptr<float>(),
                                    map.data_ptr<float>() + map.numel());
    ASSIGN_OR_RETURN(
        const cv::Mat pca,
        PrincipalComponentsImage(values, static_cast<int>(map.size(0)),
                                 static_cast<int>(map.size(1)),
                                 static_cast<int>(map.size(2))));
    RETURN_IF_ERROR(
        maps::WritePng(absl::StrCat(out_dir, "/", name, "_map_pca.png"), pca));
    ASSIGN_OR_RETURN(const torch::Tensor scores,
                     model->DecodeLabels(static_cast<int64_t>(i)));
    RETURN_IF_ERROR(
        maps::WritePng(absl::StrCat(out_dir, "/", name, "_map_labels.png"),
                       LabelScoresImage(scores)));
    const torch::Tensor decoded = model->auxiliary()
                                      ->decoder_r()
                                      ->forward(map.unsqueeze(0))[0]
                                      .contiguous();
    RETURN_IF_ERROR(
        maps::WritePng(absl::StrCat(out_dir, "/", name, "_map_image.png"),
                       DecodedImage(decoded)));
  }
  return absl::OkStatus();
}

}  // namespace

std::unique_ptr<torch::optim::Adam> MakeGeneratorOptimizer(
    DeepContextModel& model, double learning_rate,
    double map_learning_rate_scale, double map_weight_decay) {
  // The maps can memorise training tracks, so they get their own group
  // (docs/training.md).
  std::vector<torch::Tensor> map_params, net_params;
  if (model.config().use_maps) map_params = model.maps()->parameters();
  for (const torch::Tensor& p : model.generator_parameters()) {
    const bool is_map = std::any_of(
        map_params.begin(), map_params.end(), [&](const torch::Tensor& m) {
          return m.unsafeGetTensorImpl() == p.unsafeGetTensorImpl();
        });
    if (!is_map) net_params.push_back(p);
  }
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(
      net_params, std::make_unique<torch::optim::AdamOptions>(learning_rate));
  if (!map_params.empty()) {
    auto map_options = std::make_unique<torch::optim::AdamOptions>(
        learning_rate * map_learning_rate_scale);
    map_options->weight_decay(map_weight_decay);
    groups.emplace_back(map_params, std::move(map_options));
  }
  return std::make_unique<torch::optim::Adam>(
      std::move(groups), torch::optim::AdamOptions(learning_rate));
}

StepLosses TrainStep(DeepContextModel& model, const TrajectoryBatch& batch,
                     std::vector<predictor::SceneAuxInputs>& aux,
                     at::Generator& aux_generator,
                     torch::optim::Optimizer& g_opt,
                     torch::optim::Optimizer& d_opt, double g_clip,
                     double d_clip, const StepOptions& options) {
  const ModelConfig& config = model.config();
  predictor::ContextMapsImpl* maps = model.maps_or_null();
  const ParallelStep* parallel = options.parallel;
  Communicator* comm = parallel != nullptr ? parallel->comm : nullptr;
  const bool has_batch = batch.obs_abs.defined();
  // This rank's batch-mean loss as its part of the global batch's mean.
  const auto local = [parallel](const torch::Tensor& t) {
    return parallel != nullptr ? t * parallel->share : t;
  };
  const auto scalar = [](const torch::Tensor& t) {
    return t.defined() ? t.detach().reshape({1}).to(torch::kFloat64)
                       : torch::zeros({1}, torch::kFloat64);
  };

  // Discriminator step: the maps enter D detached and G runs without
  // gradient, so only D changes.
  d_opt.zero_grad();
  torch::Tensor d_loss;
  if (has_batch) {
    torch::Tensor fake_rel;
    {
      torch::NoGradGuard no_grad;
      fake_rel = model.generator()->forward(batch, maps, options.d_noise);
    }
    const torch::Tensor real_logits = model.discriminator()->forward(
        predictor::FullRealAbs(batch), predictor::FullRealRel(batch), batch,
        maps);
    const torch::Tensor fake_logits = model.discriminator()->forward(
        predictor::FullFakeAbs(batch, fake_rel),
        predictor::FullFakeRel(batch, fake_rel), batch, maps);
    d_loss =
        local(predictor::DiscriminatorLoss(real_logits, fake_logits, config));
    d_loss.backward();
  }
  torch::Tensor d_sum = scalar(d_loss);
  if (comm != nullptr) {
    AllReduceGradients(model.discriminator_parameters(), {d_sum}, *comm);
  }
  if (d_clip > 0) {
    torch::nn::utils::clip_grad_norm_(model.discriminator_parameters(), d_clip);
  }
  d_opt.step();

  // Generator step (with maps and the auxiliary map losses). The aux
  // corners come from their own generator, drawn identically on every rank.
  if (config.use_maps) {
    for (auto& a : aux) {
      a.corners = predictor::SampleAuxCorners(
          a.image.size(1), a.image.size(2), config.aux_patch_size,
          config.aux_patches_per_scene, aux_generator);
    }
    if (comm != nullptr) ShareAuxPatches(*model.maps(), aux, config, *comm);
  }
  g_opt.zero_grad();
  torch::Tensor traj, score, off_walkable, all_samples;
  bool mode = false;  // sample 0 of all_samples is the mode (z = 0)
  if (has_batch) {
    const auto noise = [&options](size_t k) {
      return k < options.g_noise.size() ? options.g_noise[k] : torch::Tensor();
    };
    torch::Tensor pred_rel;
    if (config.best_k > 1) {
      // The best_k samples in one batched pass (encoder once).
      torch::Tensor z;
      if (config.noise_dim > 0 &&
          options.g_noise.size() >= static_cast<size_t>(config.best_k)) {
        std::vector<torch::Tensor> draws;
        for (int k = 0; k < config.best_k; ++k) draws.push_back(noise(k));
        z = predictor::WithModeSample(config, torch::stack(draws));
      }
      const torch::Tensor samples =
          model.generator()->ForwardSamples(batch, maps, config.best_k, z);
      pred_rel = samples[config.best_k - 1];
      all_samples = samples;
      // With mode_first_sample, sample 0 (z = 0) is the point prediction:
      // the plain L_traj; the variety loss covers the random samples.
      mode = config.mode_first_sample && z.defined();
      traj = predictor::VarietyL2Loss(
          mode ? samples.slice(0, 1) : samples, batch.pred_rel, batch.scale,
          batch.seq_start_end, config.traj_loss_in_pixels,
          !config.variety_per_agent, config.traj_loss_ade,
          config.variety_mean_weight);
      if (mode) {
        traj = traj + predictor::TrajectoryL2Loss(
                          samples[0], batch.pred_rel, batch.scale,
                          config.traj_loss_in_pixels, config.traj_loss_ade);
      }
    } else {
      pred_rel = model.generator()->forward(batch, maps, noise(0));
      traj = predictor::TrajectoryL2Loss(pred_rel, batch.pred_rel, batch.scale,
                                         config.traj_loss_in_pixels,
                                         config.traj_loss_ade);
    }
    if (config.w_off_walkable > 0 && options.off_walkable != nullptr) {
      // Every sample's points, absolute: [K, P, B, 2] (or [P, B, 2]);
      // without the mode if asked.
      torch::Tensor rel = all_samples.defined() ? all_samples : pred_rel;
      if (config.off_walkable_random_only && mode) rel = rel.slice(0, 1);
      const torch::Tensor abs = predictor::RelativeToAbsolute(
          rel, batch.obs_abs.select(0, batch.obs_abs.size(0) - 1));
      off_walkable = local(
          predictor::OffWalkableLoss(abs, batch.scene, *options.off_walkable));
    }
    const torch::Tensor g_logits = model.discriminator()->forward(
        predictor::FullFakeAbs(batch, pred_rel),
        predictor::FullFakeRel(batch, pred_rel), batch, maps);
    score = local(predictor::GeneratorAdversarialLoss(g_logits, config));
    traj = local(traj);
  }
  predictor::AuxLosses aux_losses;
  if (config.use_maps) {
    aux_losses = model.auxiliary()->forward(*model.maps(), aux);
  }
  const predictor::GeneratorLossTerms terms =
      predictor::TotalGeneratorLoss(config, aux_losses, score, traj);
  torch::Tensor total = terms.total;
  if (off_walkable.defined())
    total = total + config.w_off_walkable * off_walkable;
  if (total.requires_grad()) total.backward();
  torch::Tensor score_sum = scalar(terms.score), traj_sum = scalar(terms.traj);
  torch::Tensor walk_sum = scalar(off_walkable);
  if (comm != nullptr) {
    AllReduceGradients(model.generator()->parameters(),
                       {score_sum, traj_sum, walk_sum}, *comm);
    // Only a map's owner updates it: drop what the other ranks' copies got
    // from the auxiliary losses (Adam skips undefined gradients).
    if (config.use_maps) {
      for (int64_t s = 0; s < model.maps()->num_scenes(); ++s) {
        if (SceneOwner(s, comm->world_size()) != comm->rank()) {
          model.maps()->map(s).mutable_grad() = torch::Tensor();
        }
      }
    }
  }
  if (g_clip > 0) {
    if (comm == nullptr) {
      torch::nn::utils::clip_grad_norm_(model.generator_parameters(), g_clip);
    } else {
      // Network gradients are equal on every rank now; map gradients live
      // on their owners.
      std::vector<torch::Tensor> replicated = model.generator()->parameters();
      std::vector<torch::Tensor> owned;
      if (config.use_maps) {
        for (const torch::Tensor& p : model.auxiliary()->parameters())
          replicated.push_back(p);
        for (int64_t s = 0; s < model.maps()->num_scenes(); ++s) {
          if (SceneOwner(s, comm->world_size()) == comm->rank())
            owned.push_back(model.maps()->map(s));
        }
      }
      ClipGradNormGlobal(replicated, owned, g_clip, *comm);
    }
  }
  g_opt.step();

  const auto value = [](const torch::Tensor& t) {
    return t.defined() ? t.item<double>() : 0.0;
  };
  StepLosses losses;
  losses.d_loss = d_sum.item<double>();
  losses.g_score = score_sum.item<double>();
  losses.g_traj = traj_sum.item<double>();
  losses.image = value(terms.image);
  losses.labels = value(terms.labels);
  losses.sparsity = value(terms.sparsity);
  losses.off_walkable = walk_sum.item<double>();
  losses.g_total =
      config.w_image * losses.image + config.w_labels * losses.labels +
      config.w_sparsity * losses.sparsity + config.w_score * losses.g_score +
      config.w_traj * losses.g_traj +
      config.w_off_walkable * losses.off_walkable;
  return losses;
}

absl::Status RenderLearnedMaps(const std::string& model_dir,
                               const std::string& out_dir) {
  return TorchCall("rendering maps",
                   [&]() { return RenderLearnedMapsImpl(model_dir, out_dir); });
}

absl::StatusOr<TrainResult> Train(const std::vector<SceneTrainingData>& scenes,
                                  const TrainOptions& options) {
  return TorchCall("training", [&]() { return TrainImpl(scenes, options); });
}

absl::StatusOr<std::unique_ptr<WindowPredictor>> LoadLearnedPredictor(
    const std::string& model_dir, const std::string& name, int threads,
    uint64_t seed, bool zero_maps, const std::vector<AddedScene>& added,
    const SampleSelection& selection) {
  return TorchCall(
      "loading model",
      [&]() -> absl::StatusOr<std::unique_ptr<WindowPredictor>> {
        at::set_num_threads(std::max(1, threads));
        ASSIGN_OR_RETURN(auto description, ReadModelJson(model_dir));
        std::vector<SavedScene>& scenes = description.second;
        const size_t trained = scenes.size();
        for (const AddedScene& a : added)
          scenes.push_back({a.name, {a.height, a.width}, a.scale});
        std::vector<predictor::MapSize> sizes;
        for (const SavedScene& s : scenes) sizes.push_back(s.size);
        ASSIGN_OR_RETURN(std::unique_ptr<DeepContextModel> model,
                         DeepContextModel::Create(description.first, sizes));
        RETURN_IF_ERROR(model->LoadNetworks(model_dir));
        if (model->config().use_maps) {
          for (size_t i = 0; i < scenes.size(); ++i) {
            const std::string file =
                i < trained ? absl::StrCat(model_dir, "/maps/", i, "/map.pt")
                            : added[i - trained].map_file;
            RETURN_IF_ERROR(model->LoadMap(static_cast<int64_t>(i), file));
          }
        }
        model->train(false);
        if (zero_maps && model->config().use_maps) {
          torch::NoGradGuard no_grad;
          for (int64_t i = 0; i < model->maps()->num_scenes(); ++i)
            model->maps()->map(i).zero_();
        }
        if (selection.ground == SampleSelection::Ground::kMap &&
            !model->config().use_maps) {
          return absl::InvalidArgumentError(
              absl::StrCat(model_dir,
                           ": selecting samples on the map needs a model with "
                           "maps"));
        }
        return std::unique_ptr<WindowPredictor>(
            std::make_unique<LearnedPredictor>(
                name, std::move(model), std::move(scenes), seed, selection));
      });
}

}  // namespace dcm::trainer
