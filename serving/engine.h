// The LibTorch boundary of the server: loading weights and map versions,
// encoding an uploaded image into a map, warm-up, and batched prediction.
// Every LibTorch exception is caught in engine.cc and returned as a Status.
// This header includes no LibTorch header (the tensors live behind the
// opaque Rep of LoadedWeights / LoadedMap, defined in engine.cc).
//
// Noise rule (what `WindowInput::seed` means; reproducible outside the
// server). Let K = num_samples, d = config.noise_dim, B_w = the window's
// agent count, R_w = 1 for NoiseMix::kGlobal and B_w for kPerAgent. For a
// window with seed s != 0 its noise is
//   g = at::detail::createCPUGenerator(s);
//   z_w = torch::randn({K, R_w, d}, g)               (NoiseType::kGaussian)
//   z_w = torch::rand({K, R_w, d}, g) * 2.0 - 1.0    (NoiseType::kUniform)
// (float32), so it depends only on (s, K, B_w) and the config, never on the
// other windows of the call. The windows' z_w are concatenated along dim 1
// into the [K, S or B, d] tensor DeepContextModel::Predict(batch, K,
// nullopt, noise) takes; the result equals that call for the same
// checkpoint and batch (serving_test checks it). Seed 0 draws s from a
// process-wide thread-safe random source (a different s every window).
// A window with walkable_candidates M > K draws with K replaced by M, and
// returns per agent the K that predictor::SelectOnGround keeps on the
// map's WalkableGround (the mode first when config.mode_first_sample).
#ifndef DCM_SERVING_ENGINE_H_
#define DCM_SERVING_ENGINE_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "predictor/model_config.h"
#include "predictor/sample_selection.h"
#include "serving/servable.h"

namespace dcm::serving {

// One weights version: the generator (and, with use_maps, MapEncoder_R of
// the map auxiliary networks), in eval mode. Immutable; thread-safe.
class LoadedWeights {
 public:
  struct Rep;  // engine.cc
  explicit LoadedWeights(std::unique_ptr<Rep> rep);
  ~LoadedWeights();
  LoadedWeights(const LoadedWeights&) = delete;
  LoadedWeights& operator=(const LoadedWeights&) = delete;

  int64_t version() const;
  const predictor::ModelConfig& config() const;
  // Bytes of the loaded tensors (parameters and buffers).
  int64_t bytes() const;
  const Rep& rep() const { return *rep_; }

 private:
  const std::unique_ptr<Rep> rep_;
};

// One scene's [F, H, W] float32 map of one map version. Immutable.
class LoadedMap {
 public:
  struct Rep;  // engine.cc
  explicit LoadedMap(std::unique_ptr<Rep> rep);
  ~LoadedMap();
  LoadedMap(const LoadedMap&) = delete;
  LoadedMap& operator=(const LoadedMap&) = delete;

  int64_t features() const;
  int64_t height() const;
  int64_t width() const;
  int64_t bytes() const;
  const Rep& rep() const { return *rep_; }

 private:
  const std::unique_ptr<Rep> rep_;
};

// Where `map` (loaded for `weights`) is not walkable: MapDecoder_S's
// walkable score is negative (predictor::DecodeWalkableGround). Decoded on
// the first call and kept with the map (then counted in map.bytes(), one
// byte per pixel); thread-safe. FAILED_PRECONDITION for weights without
// maps or trained without labels (use_labels = false: their decoder never
// learned walkability); INTERNAL if decoding fails.
absl::StatusOr<const predictor::GroundImage*> WalkableGround(
    const LoadedMap& map, const LoadedWeights& weights);

// Sets LibTorch's intra-op thread count (process-wide; n >= 1).
void SetTorchThreads(int n);

// Loads the networks in `dir` (generator.pt, discriminator.pt, and with
// use_maps map_auxiliary.pt, as DeepContextModel::SaveNetworks writes them)
// for `config`. Every tensor's name and shape is checked against the
// config; the discriminator is read (and so checked) but not kept.
// NOT_FOUND for a missing file, DATA_LOSS for an unreadable one,
// INVALID_ARGUMENT naming file, tensor and shapes on a mismatch.
absl::StatusOr<std::shared_ptr<const LoadedWeights>> LoadWeights(
    const std::string& dir, const predictor::ModelConfig& config,
    int64_t version);

// Loads a map file (archive key "map", as DeepContextModel::SaveMap writes)
// and checks it is float32 [weights.config().map_features, height, width].
// INVALID_ARGUMENT naming the file and both shapes on a mismatch; NOT_FOUND
// / DATA_LOSS as above.
absl::StatusOr<std::shared_ptr<const LoadedMap>> LoadMap(
    const std::string& file, const LoadedWeights& weights, int64_t height,
    int64_t width);

// Encodes an image into a map with `weights`' MapEncoder_R (eval mode, the
// whole image at once) and writes it to `file` in the map format LoadMap
// reads. `rgb` is [3][height][width] RGB in [0, 1] (channel-major), exactly
// as the trainer prepares reference images (byte / 255). Returns the map's
// [F, H, W]. FAILED_PRECONDITION if the weights have no maps;
// INVALID_ARGUMENT for a size mismatch or an image under 32 px a side.
absl::StatusOr<std::array<int64_t, 3>> EncodeImageToMapFile(
    const LoadedWeights& weights, const std::vector<float>& rgb,
    int64_t height, int64_t width, const std::string& file);

// Runs one prediction on a synthetic two-agent window in the middle of the
// scene (seed 1, 2 samples) and checks the output is finite. INTERNAL when
// it is not or the call fails. `servable->map` may be null only for
// weights without maps; for weights with maps and no map, a zero map of
// the scene size is used (checks the networks alone).
absl::Status WarmUp(const std::shared_ptr<const Servable>& servable);

// Predicts every window in one generator call (windows of several scenes
// may be mixed). Precondition: all windows share one LoadedWeights (the
// same servable->weights pointer; FAILED_PRECONDITION otherwise) and were
// validated (point counts, finite coordinates; INVALID_ARGUMENT otherwise).
// A window of weights with maps needs servable->map; one with
// walkable_candidates > num_samples needs WalkableGround (its error
// otherwise). Noise: see the top of
// this file. Returns one WindowSamples per window, in order.
// `timing`, when not null, gets where the call's time went.
// Thread-safe: several threads may predict on the same weights at once.
absl::StatusOr<std::vector<WindowSamples>> PredictWindows(
    absl::Span<const WindowInput* const> windows,
    PredictTiming* timing = nullptr);

}  // namespace dcm::serving

#endif  // DCM_SERVING_ENGINE_H_
