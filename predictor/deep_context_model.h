// DeepContextModel: the generator, discriminator, context maps and auxiliary
// map networks of one trained model, its parameter groups, checkpoints and
// prediction.
//
// Checkpoint layout (SaveNetworks / SaveMap; Save writes both):
//   <dir>/generator.pt       TrajectoryGenerator parameters
//   <dir>/discriminator.pt   TrajectoryDiscriminator parameters
//   <dir>/map_auxiliary.pt   MapAuxiliary parameters + BN buffers (use_maps)
//   <file> (e.g. <maps_dir>/<scene>/map.pt)  one scene's [F, H, W] map,
//                            archive key "map"
// Save(dir) puts the maps at <dir>/maps/<index>/map.pt. The config is not
// written: it belongs to the caller's manifest (ModelConfigToJson).
#ifndef DCM_PREDICTOR_DEEP_CONTEXT_MODEL_H_
#define DCM_PREDICTOR_DEEP_CONTEXT_MODEL_H_

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "predictor/context_maps.h"
#include "predictor/map_auxiliary.h"
#include "predictor/model_config.h"
#include "predictor/sgan.h"

namespace dcm::predictor {

// Size of one scene's map (= its reference image).
struct MapSize {
  int64_t height = 0;
  int64_t width = 0;
};

// The map file format checkpoints and the server share: one archive holding
// the [F, H, W] float tensor under "map". ReadMapFile returns NOT_FOUND when
// the file is missing and DATA_LOSS when it is not an archive or holds no
// map; it checks no shape (callers know what to expect). WriteMapFile does
// not create directories. Neither throws.
absl::StatusOr<torch::Tensor> ReadMapFile(const std::string& file);
absl::Status WriteMapFile(const torch::Tensor& map, const std::string& file);

// Not thread-safe for training or loading. Predict may run concurrently
// from several threads once loading is done (it only reads parameters).
class DeepContextModel {
 public:
  // Builds a freshly initialised model with one map per entry of `scenes`
  // (index = position). Parameters come from the global torch generator
  // (seed with torch::manual_seed first for reproducibility).
  // INVALID_ARGUMENT for a bad config or a non-positive map size.
  static absl::StatusOr<std::unique_ptr<DeepContextModel>> Create(
      const ModelConfig& config, const std::vector<MapSize>& scenes);

  DeepContextModel(const DeepContextModel&) = delete;
  DeepContextModel& operator=(const DeepContextModel&) = delete;

  const ModelConfig& config() const { return config_; }
  const std::vector<MapSize>& scenes() const { return scenes_; }
  TrajectoryGenerator& generator() { return generator_; }
  TrajectoryDiscriminator& discriminator() { return discriminator_; }
  ContextMaps& maps() { return maps_; }
  // Empty holder (is_empty()) when !use_maps: the aux networks are not built.
  MapAuxiliary& auxiliary() { return auxiliary_; }
  // The maps to pass to forward(): nullptr when !use_maps.
  ContextMapsImpl* maps_or_null() {
    return config_.use_maps ? maps_.get() : nullptr;
  }

  // Parameters of the generator optimiser: generator + (use_maps) maps +
  // MapAuxiliary. Of the discriminator optimiser: discriminator only. The two
  // sets are disjoint (D has its own MapDecoder_P).
  std::vector<torch::Tensor> generator_parameters() const;
  std::vector<torch::Tensor> discriminator_parameters() const;

  // Sets train / eval mode on every module (only MapEncoder_R's BatchNorm
  // depends on it).
  void train(bool on = true);

  // Writes / reads the three network files in `dir` (created if missing).
  // Load validates every tensor's name and shape against this model's config
  // before changing anything: NOT_FOUND for a missing file, DATA_LOSS for an
  // unreadable file or missing tensor, INVALID_ARGUMENT naming the file, the
  // tensor and expected vs found shape. Never throws.
  absl::Status SaveNetworks(const std::string& dir) const;
  absl::Status LoadNetworks(const std::string& dir);

  // Writes / reads the map of scene `index` as one file (parent directories
  // created). Load checks [F, H, W] against config and scenes()[index]
  // (INVALID_ARGUMENT: "<file>: map of scene 2 has shape [3, 40, 50],
  // expected [2, 40, 50]"), NOT_FOUND / DATA_LOSS as above. Never throws.
  absl::Status SaveMap(int64_t index, const std::string& file) const;
  absl::Status LoadMap(int64_t index, const std::string& file);

  // SaveNetworks(dir) and, with use_maps, SaveMap(i, dir/maps/<i>/map.pt).
  absl::Status Save(const std::string& dir) const;
  absl::Status Load(const std::string& dir);

  // Draws num_samples predictions under c10::InferenceMode (no mode change:
  // the generator has no dropout/BN). noise: undefined -> drawn from
  // `generator` (or the global one), sample 0 at z = 0 when
  // config.mode_first_sample; else [K, S or B, noise_dim], used as given.
  // Returns [K, P, B, 2] absolute pixels; INVALID_ARGUMENT for a bad batch.
  absl::StatusOr<torch::Tensor> Predict(
      const TrajectoryBatch& batch, int num_samples,
      c10::optional<at::Generator> generator = c10::nullopt,
      torch::Tensor noise = {});

  // MapDecoder_S's label scores over scene `index`'s whole map (zero-padded
  // by kMapDecoderSHalo), under c10::InferenceMode: [2, H, W] float,
  // channel 0 walkable, 1 obstacle (L_labels trains them towards +1 where a
  // label says yes, -1 where it says no). FAILED_PRECONDITION for a model
  // without maps, INVALID_ARGUMENT for a bad index. Never throws.
  absl::StatusOr<torch::Tensor> DecodeLabels(int64_t index);

 private:
  DeepContextModel(const ModelConfig& config, std::vector<MapSize> scenes);

  const ModelConfig config_;
  const std::vector<MapSize> scenes_;
  TrajectoryGenerator generator_{nullptr};
  TrajectoryDiscriminator discriminator_{nullptr};
  ContextMaps maps_{nullptr};
  MapAuxiliary auxiliary_{nullptr};
};

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_DEEP_CONTEXT_MODEL_H_
