// The one serving file that includes LibTorch. Every entry point catches
// LibTorch exceptions through predictor::TorchCall.
#include "serving/engine.h"

#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <random>
#include <unordered_map>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/status.h"
#include "predictor/context_maps.h"
#include "predictor/deep_context_model.h"
#include "predictor/map_auxiliary.h"
#include "predictor/sample_selection.h"
#include "predictor/sgan.h"
#include "predictor/torch_call.h"

namespace dcm::serving {

struct LoadedWeights::Rep {
  int64_t version = 0;
  predictor::ModelConfig config;
  // Holds the generator and (use_maps) the auxiliary networks; its own
  // ContextMaps has no scene and its discriminator is released after load.
  std::unique_ptr<predictor::DeepContextModel> model;
  int64_t bytes = 0;
};

struct LoadedMap::Rep {
  torch::Tensor map;  // [F, H, W] float32, contiguous, inference tensor
  // The walkable ground MapDecoder_S decodes from `map`, on first use
  // (WalkableGround): most maps are never asked to select samples.
  mutable std::once_flag ground_once;
  mutable absl::Status ground_status;
  mutable predictor::GroundImage ground;
  mutable std::atomic<int64_t> ground_bytes{0};
};

LoadedWeights::LoadedWeights(std::unique_ptr<Rep> rep) : rep_(std::move(rep)) {}
LoadedWeights::~LoadedWeights() = default;
int64_t LoadedWeights::version() const { return rep_->version; }
const predictor::ModelConfig& LoadedWeights::config() const {
  return rep_->config;
}
int64_t LoadedWeights::bytes() const { return rep_->bytes; }

LoadedMap::LoadedMap(std::unique_ptr<Rep> rep) : rep_(std::move(rep)) {}
LoadedMap::~LoadedMap() = default;
int64_t LoadedMap::features() const { return rep_->map.size(0); }
int64_t LoadedMap::height() const { return rep_->map.size(1); }
int64_t LoadedMap::width() const { return rep_->map.size(2); }
int64_t LoadedMap::bytes() const {
  return static_cast<int64_t>(rep_->map.nbytes()) +
         rep_->ground_bytes.load(std::memory_order_relaxed);
}

namespace {

using predictor::TorchCall;


std::string Shape(c10::IntArrayRef sizes) {
  std::string s = "[";
  for (size_t d = 0; d < sizes.size(); ++d)
    absl::StrAppend(&s, d == 0 ? "" : ", ", sizes[d]);
  return s + "]";
}

int64_t ModuleBytes(const torch::nn::Module& module) {
  int64_t n = 0;
  for (const auto& p : module.parameters(true)) n += p.nbytes();
  for (const auto& b : module.buffers(true)) n += b.nbytes();
  return n;
}

// A seed for a window without one: process-wide, thread-safe, never 0.
uint64_t FreshSeed() {
  static std::mutex mu;
  static std::mt19937_64 engine{std::random_device{}()};
  std::lock_guard<std::mutex> lock(mu);
  uint64_t s = 0;
  while (s == 0) s = engine();
  return s;
}

// The noise of one window (the rule at the top of engine.h).
torch::Tensor WindowNoise(const predictor::ModelConfig& config, uint64_t seed,
                          int64_t k, int64_t agents) {
  const int64_t rows =
      config.noise_mix == predictor::NoiseMix::kGlobal ? 1 : agents;
  at::Generator gen = at::detail::createCPUGenerator(seed);
  const std::vector<int64_t> shape = {k, rows, config.noise_dim};
  if (config.noise_type == predictor::NoiseType::kGaussian)
    return torch::randn(shape, gen, torch::kFloat);
  return torch::rand(shape, gen, torch::kFloat) * 2.0 - 1.0;
}

// Samples a window draws: walkable_candidates when that exceeds num_samples.
int DrawsOf(const WindowInput& w) {
  return std::max(w.num_samples, w.walkable_candidates);
}

}  // namespace

absl::StatusOr<const predictor::GroundImage*> WalkableGround(
    const LoadedMap& map, const LoadedWeights& weights) {
  const predictor::ModelConfig& config = weights.config();
  if (!config.use_maps || !config.use_labels) {
    return absl::FailedPreconditionError(absl::StrCat(
        "weights v", weights.version(),
        config.use_maps ? " were trained without labels (use_labels=false): "
                          "their MapDecoder_S never learned walkable ground"
                        : " have no maps (use_maps=false)"));
  }
  const LoadedMap::Rep& rep = map.rep();
  std::call_once(rep.ground_once, [&]() {
    rep.ground_status = TorchCall("WalkableGround", [&]() -> absl::Status {
      c10::InferenceMode guard;
      rep.ground = predictor::DecodeWalkableGround(
          *weights.rep().model->auxiliary()->decoder_s(), rep.map);
      return absl::OkStatus();
    });
    if (rep.ground_status.ok()) {
      rep.ground_bytes.store(static_cast<int64_t>(rep.ground.off.size()),
                             std::memory_order_relaxed);
    }
  });
  if (!rep.ground_status.ok()) return rep.ground_status;
  return &rep.ground;
}

void SetTorchThreads(int n) { at::set_num_threads(n < 1 ? 1 : n); }

absl::StatusOr<std::shared_ptr<const LoadedWeights>> LoadWeights(
    const std::string& dir, const predictor::ModelConfig& config,
    int64_t version) {
  auto rep = std::make_unique<LoadedWeights::Rep>();
  rep->version = version;
  rep->config = config;
  ASSIGN_OR_RETURN(rep->model,
                   predictor::DeepContextModel::Create(config, /*scenes=*/{}));
  RETURN_IF_ERROR(rep->model->LoadNetworks(dir));
  RETURN_IF_ERROR(TorchCall("LoadWeights", [&]() -> absl::Status {
    rep->model->train(false);
    // Serving never runs the discriminator: free it.
    rep->model->discriminator() = predictor::TrajectoryDiscriminator(nullptr);
    rep->bytes = ModuleBytes(*rep->model->generator());
    if (config.use_maps) rep->bytes += ModuleBytes(*rep->model->auxiliary());
    return absl::OkStatus();
  }));
  return std::shared_ptr<const LoadedWeights>(
      std::make_shared<LoadedWeights>(std::move(rep)));
}

absl::StatusOr<std::shared_ptr<const LoadedMap>> LoadMap(
    const std::string& file, const LoadedWeights& weights, int64_t height,
    int64_t width) {
  torch::Tensor map;
  {
    c10::InferenceMode guard;  // the server never trains a map
    ASSIGN_OR_RETURN(map, predictor::ReadMapFile(file));
  }
  const int64_t f = weights.config().map_features;
  if (map.dim() != 3 || map.size(0) != f || map.size(1) != height ||
      map.size(2) != width || map.scalar_type() != torch::kFloat) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": map has shape ", Shape(map.sizes()), " (",
        c10::toString(map.scalar_type()), "), expected [", f, ", ", height,
        ", ", width, "] (Float) = [map_features of weights v",
        weights.version(), ", scene height, scene width]"));
  }
  auto rep = std::make_unique<LoadedMap::Rep>();
  RETURN_IF_ERROR(TorchCall("LoadMap", [&]() -> absl::Status {
    c10::InferenceMode guard;
    rep->map = map.contiguous();
    return absl::OkStatus();
  }));
  return std::shared_ptr<const LoadedMap>(
      std::make_shared<LoadedMap>(std::move(rep)));
}

absl::StatusOr<std::array<int64_t, 3>> EncodeImageToMapFile(
    const LoadedWeights& weights, const std::vector<float>& rgb,
    int64_t height, int64_t width, const std::string& file) {
  if (!weights.config().use_maps) {
    return absl::FailedPreconditionError(absl::StrCat(
        "weights v", weights.version(), " have no maps (use_maps=false)"));
  }
  if (height < 32 || width < 32 ||
      static_cast<int64_t>(rgb.size()) != 3 * height * width) {
    return absl::InvalidArgumentError(
        absl::StrCat("image: need [3, H, W] with H, W >= 32; got ", rgb.size(),
                     " values for ", height, " x ", width));
  }
  std::array<int64_t, 3> shape{};
  RETURN_IF_ERROR(TorchCall("EncodeImage", [&]() -> absl::Status {
    c10::InferenceMode guard;
    const torch::Tensor image =
        torch::from_blob(const_cast<float*>(rgb.data()), {1, 3, height, width},
                         torch::kFloat);
    predictor::MapEncoderR encoder = weights.rep().model->auxiliary()->encoder_r();
    const torch::Tensor map = encoder->forward(image)[0].contiguous().clone();
    if (!torch::isfinite(map).all().item<bool>())
      return absl::InternalError("EncodeImage: map is not finite");
    for (int d = 0; d < 3; ++d) shape[d] = map.size(d);
    return predictor::WriteMapFile(map, file);
  }));
  return shape;
}

absl::StatusOr<std::vector<WindowSamples>> PredictWindows(
    absl::Span<const WindowInput* const> windows, PredictTiming* timing) {
  const absl::Time start = absl::Now();
  if (windows.empty()) return std::vector<WindowSamples>{};
  for (const WindowInput* w : windows) {
    if (w == nullptr || w->servable == nullptr ||
        w->servable->weights == nullptr) {
      return absl::InvalidArgumentError("PredictWindows: window without model");
    }
  }
  const LoadedWeights& weights = *windows[0]->servable->weights;
  const predictor::ModelConfig& config = weights.config();
  const int obs = config.obs_len, pred = config.pred_len;
  int k = 0, draws = 0;
  int64_t agents = 0;
  for (const WindowInput* w : windows) {
    if (w->servable->weights.get() != &weights) {
      return absl::FailedPreconditionError(
          "PredictWindows: windows of different weights versions");
    }
    if (config.use_maps && w->servable->map == nullptr)
      return absl::InvalidArgumentError("PredictWindows: window without map");
    if (w->observed.empty())
      return absl::InvalidArgumentError("PredictWindows: window without agent");
    if (w->num_samples < 1)
      return absl::InvalidArgumentError("PredictWindows: num_samples < 1");
    if (w->walkable_candidates < 0) {
      return absl::InvalidArgumentError(
          "PredictWindows: walkable_candidates < 0");
    }
    if (k != 0 && (w->num_samples != k || DrawsOf(*w) != draws)) {
      // Different K (or draws) per window: predict them apart (one loop
      // bound).
      std::vector<WindowSamples> out;
      for (const WindowInput* one : windows) {
        PredictTiming one_timing;
        ASSIGN_OR_RETURN(std::vector<WindowSamples> r,
                         PredictWindows(absl::MakeConstSpan(&one, 1),
                                        &one_timing));
        out.push_back(std::move(r[0]));
        if (timing != nullptr) {
          timing->inputs += one_timing.inputs;
          timing->model += one_timing.model;
          timing->outputs += one_timing.outputs;
        }
      }
      return out;
    }
    k = w->num_samples;
    draws = DrawsOf(*w);
    for (const auto& track : w->observed) {
      if (static_cast<int>(track.size()) != obs) {
        return absl::InvalidArgumentError(
            absl::StrCat("PredictWindows: an agent has ", track.size(),
                         " observed points, the model needs ", obs));
      }
      for (const Point2& p : track) {
        if (!std::isfinite(p.x) || !std::isfinite(p.y))
          return absl::InvalidArgumentError(
              "PredictWindows: non-finite coordinate");
      }
    }
    agents += static_cast<int64_t>(w->observed.size());
  }
  // The grounds to select on, decoded before the forward pass.
  std::vector<const predictor::GroundImage*> grounds(windows.size(), nullptr);
  if (draws > k) {
    for (size_t w = 0; w < windows.size(); ++w) {
      ASSIGN_OR_RETURN(grounds[w],
                       WalkableGround(*windows[w]->servable->map, weights));
    }
  }

  std::vector<WindowSamples> out;
  RETURN_IF_ERROR(TorchCall("PredictWindows", [&]() -> absl::Status {
    c10::InferenceMode guard;
    const int64_t s = static_cast<int64_t>(windows.size());
    std::vector<float> abs(static_cast<size_t>(obs) * agents * 2);
    std::vector<int64_t> scene(agents), sse(2 * s);
    std::vector<float> scale(agents);
    // The call's maps: one index per distinct LoadedMap.
    auto maps = std::make_shared<predictor::ContextMapsImpl>(
        predictor::ContextMapsOptions{.features = config.map_features});
    std::unordered_map<const LoadedMap*, int64_t> map_index;
    std::vector<torch::Tensor> noise;
    int64_t b = 0;
    for (int64_t w = 0; w < s; ++w) {
      const WindowInput& in = *windows[w];
      int64_t index = 0;
      if (config.use_maps) {
        const LoadedMap* m = in.servable->map.get();
        auto it = map_index.find(m);
        if (it == map_index.end()) {
          it = map_index.emplace(m, maps->AddMap(m->rep().map)).first;
        }
        index = it->second;
      }
      sse[2 * w] = b;
      for (const auto& track : in.observed) {
        for (int t = 0; t < obs; ++t) {
          abs[(static_cast<size_t>(t) * agents + b) * 2] =
              static_cast<float>(track[t].x);
          abs[(static_cast<size_t>(t) * agents + b) * 2 + 1] =
              static_cast<float>(track[t].y);
        }
        scene[b] = index;
        scale[b] = static_cast<float>(in.servable->scene.scale);
        ++b;
      }
      sse[2 * w + 1] = b;
      if (config.noise_dim > 0) {
        noise.push_back(WindowNoise(config, in.seed != 0 ? in.seed : FreshSeed(),
                                    draws,
                                    static_cast<int64_t>(in.observed.size())));
      }
    }
    predictor::TrajectoryBatch batch;
    batch.obs_abs =
        torch::from_blob(abs.data(), {obs, agents, 2}, torch::kFloat).clone();
    batch.obs_rel = torch::zeros_like(batch.obs_abs);
    batch.obs_rel.slice(0, 1) =
        batch.obs_abs.slice(0, 1) - batch.obs_abs.slice(0, 0, obs - 1);
    batch.scene =
        torch::from_blob(scene.data(), {agents}, torch::kInt64).clone();
    batch.scale = torch::from_blob(scale.data(), {agents}, torch::kFloat).clone();
    batch.seq_start_end =
        torch::from_blob(sse.data(), {s, 2}, torch::kInt64).clone();
    const torch::Tensor z = noise.empty()
                                ? torch::Tensor()
                                : predictor::WithModeSample(
                                      config, torch::cat(noise, 1));
    predictor::TrajectoryGenerator generator = weights.rep().model->generator();
    const torch::Tensor last = batch.obs_abs.select(0, obs - 1);
    const absl::Time model_start = absl::Now();
    // All samples in one batched pass (the encoder runs once).
    const torch::Tensor result =
        (torch::cumsum(generator->ForwardSamples(
                           batch, config.use_maps ? maps.get() : nullptr,
                           draws, z),
                       1) +
         last.unsqueeze(0).unsqueeze(0))
            .to(torch::kDouble)
            .contiguous();  // [K, P, B, 2]
    const absl::Time model_end = absl::Now();
    if (timing != nullptr) {
      timing->inputs = absl::ToDoubleSeconds(model_start - start);
      timing->model = absl::ToDoubleSeconds(model_end - model_start);
    }
    const double* r = result.data_ptr<double>();
    out.resize(s);
    for (int64_t w = 0; w < s; ++w) {
      const int64_t begin = sse[2 * w], end = sse[2 * w + 1];
      WindowSamples& ws = out[w];
      ws.assign(draws, std::vector<std::vector<Point2>>(
                           end - begin, std::vector<Point2>(pred)));
      for (int i = 0; i < draws; ++i)
        for (int t = 0; t < pred; ++t)
          for (int64_t a = begin; a < end; ++a) {
            const double* p = r + ((static_cast<int64_t>(i) * pred + t) * agents + a) * 2;
            ws[i][a - begin][t] = Point2{p[0], p[1]};
          }
      if (draws == k) continue;
      // Keep, per agent, the k candidates least off walkable ground.
      ASSIGN_OR_RETURN(
          ws, predictor::SelectEachAgentOnGround(*grounds[w], std::move(ws), k,
                                                 config.mode_first_sample));
    }
    if (timing != nullptr)
      timing->outputs = absl::ToDoubleSeconds(absl::Now() - model_end);
    return absl::OkStatus();
  }));
  return out;
}

absl::Status WarmUp(const std::shared_ptr<const Servable>& servable) {
  if (servable == nullptr || servable->weights == nullptr)
    return absl::InternalError("WarmUp: no weights");
  const predictor::ModelConfig& config = servable->weights->config();
  std::shared_ptr<const Servable> use = servable;
  const int64_t h = servable->scene.height > 0 ? servable->scene.height : 64;
  const int64_t w = servable->scene.width > 0 ? servable->scene.width : 64;
  if (config.use_maps && servable->map == nullptr) {
    auto rep = std::make_unique<LoadedMap::Rep>();
    RETURN_IF_ERROR(TorchCall("WarmUp", [&]() -> absl::Status {
      c10::InferenceMode guard;
      rep->map = torch::zeros({config.map_features, h, w});
      return absl::OkStatus();
    }));
    auto copy = std::make_shared<Servable>(*servable);
    copy->map = std::make_shared<LoadedMap>(std::move(rep));
    copy->scene.height = h;
    copy->scene.width = w;
    use = copy;
  }
  WindowInput in;
  in.servable = use;
  in.num_samples = 2;
  in.seed = 1;
  const double step = std::max(1.0, servable->scene.scale) * 0.5;
  for (int a = 0; a < 2; ++a) {
    std::vector<Point2> track;
    for (int t = 0; t < config.obs_len; ++t) {
      track.push_back({w / 2.0 + (a == 0 ? 1 : -1) * step * (t - config.obs_len),
                       h / 2.0 + a * 3.0});
    }
    in.observed.push_back(std::move(track));
  }
  const WindowInput* ptr = &in;
  absl::StatusOr<std::vector<WindowSamples>> r =
      PredictWindows(absl::MakeConstSpan(&ptr, 1));
  if (!r.ok()) {
    return absl::InternalError(
        absl::StrCat("warm-up prediction failed: ", r.status().message()));
  }
  for (const auto& sample : (*r)[0])
    for (const auto& agent : sample)
      for (const Point2& p : agent)
        if (!std::isfinite(p.x) || !std::isfinite(p.y))
          return absl::InternalError("warm-up prediction is not finite");
  return absl::OkStatus();
}

}  // namespace dcm::serving
