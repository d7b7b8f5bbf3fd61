// Context maps (one learnable [F, H, W] tensor per scene), the batch of
// trajectories the networks consume, and PatchSelection.
//
// Coordinates: pixels, x = column, y = row, (0, 0) = centre of the top-left
// pixel (the convention of common/geometry.h and maps/). The pixel holding a
// point is (round(x), round(y)) with round(v) = floor(v + 0.5).
#ifndef DCM_PREDICTOR_CONTEXT_MAPS_H_
#define DCM_PREDICTOR_CONTEXT_MAPS_H_

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "absl/status/status.h"

namespace dcm::predictor {

// Trajectories of B agents from S windows, time-major (SGAN layout). All
// tensors are CPU. O = obs_len, P = pred_len.
struct TrajectoryBatch {
  // [O, B, 2] float32, observed absolute positions in pixels.
  torch::Tensor obs_abs;
  // [O, B, 2] float32, rel_t = abs_t - abs_{t-1} per agent, rel_0 = 0.
  torch::Tensor obs_rel;
  // [P, B, 2] float32 future positions / displacements (rel_0 of the future
  // = pred_abs_0 - obs_abs_{O-1}). Undefined at inference.
  torch::Tensor pred_abs;
  torch::Tensor pred_rel;
  // [B] int64, index of the agent's scene in the model's ContextMaps.
  torch::Tensor scene;
  // [B] float32, pixels per normalised unit of the agent's scene (e.g. pixels
  // per metre). The networks see displacements / scale and multiply their
  // output by scale; the maps are indexed with absolute pixels.
  torch::Tensor scale;
  // [S, 2] int64, the agents of window s are rows [start, end); windows are
  // contiguous, in order, cover [0, B) and have >= 1 agent.
  torch::Tensor seq_start_end;
  // Optional [O, B, 2] float32 pixels added to obs_abs where the generator
  // reads its map patches, and nowhere else (pooling, the discriminator and
  // the outputs use obs_abs). The trainer's patch jitter
  // (ModelConfig::patch_jitter_px) fills it; undefined = none.
  torch::Tensor patch_offset;

  int64_t num_agents() const { return obs_abs.size(1); }
  int64_t num_windows() const { return seq_start_end.size(0); }
};

// Returns OK if all defined tensors have the shapes, dtypes and consistency
// above (pred_* may be undefined unless `require_future`); INVALID_ARGUMENT
// naming the field otherwise. Scene indices are checked against num_scenes
// when num_scenes >= 0.
absl::Status ValidateBatch(const TrajectoryBatch& batch, int obs_len,
                           int pred_len, bool require_future,
                           int64_t num_scenes = -1);

// Crops square patches of side `size` from `map` [C, H, W] (any float
// dtype): patch n samples rows top_left[n,1] + i * stride and columns
// top_left[n,0] + j * stride for i, j in [0, size); `top_left` is [N, 2]
// int64 (x = column, y = row). stride = 1 is a plain crop; stride s > 1 reads
// a size x size grid spread over a window of (size - 1) * s + 1 pixels (a
// dilated read: the same values per patch, a wider view). Pixels outside the
// image read as 0 (zero padding) and get no gradient. One gather
// (index_select), differentiable w.r.t. `map`; without autograd (GradMode off
// or a map without grad) a float map is cropped by copies (same values).
// Returns [N, C, size, size].
torch::Tensor CropPatches(const torch::Tensor& map,
                          const torch::Tensor& top_left, int64_t size,
                          int64_t stride = 1);

// Returns the top-left corners [N, 2] int64 of the size-p patches centred at
// `centres` [N, 2] float (pixels, x = column): the centre pixel
// c = round(centre) sits at patch index p / 2 (integer division), i.e. the
// patch samples c + (k - p/2) * stride for k in [0, p). For p = 10, stride 1:
// 5 pixels before the centre pixel, the centre, 4 after.
torch::Tensor PatchCorners(const torch::Tensor& centres, int64_t patch_size,
                           int64_t stride = 1);

// The paper's PatchSelection(M_l, x): map [F, H, W], centres [N, 2] pixels
// -> [N, F, p, p] = CropPatches(map, PatchCorners(centres, p, s), p, s). The
// paper's is stride 1 (ModelConfig::patch_stride).
torch::Tensor PatchSelection(const torch::Tensor& map,
                             const torch::Tensor& centres, int64_t patch_size,
                             int64_t stride = 1);

struct ContextMapsOptions {
  // F_map, channels of every map.
  int64_t features = 2;
  // Std of the N(0, std^2) initialisation of each map.
  double init_std = 0.1;
};

// One learnable map per scene, registered as parameter "map_<index>" with
// shape [F, H_l, W_l] (the reference image's size). Scenes are added once, in
// a fixed order, before optimisers are built. Not thread-safe for AddScene;
// concurrent reads (Select under InferenceMode) are fine.
class ContextMapsImpl : public torch::nn::Module {
 public:
  explicit ContextMapsImpl(ContextMapsOptions options = {});

  // Adds a scene with an [F, height, width] map drawn from N(0, init_std^2)
  // using the global torch generator (seed with torch::manual_seed), and
  // returns its index (0, 1, ...).
  int64_t AddScene(int64_t height, int64_t width);

  // Adds a scene whose map is `map` [features(), H, W] float32 (shared, not
  // copied, and not registered as a parameter: a read-only view for
  // inference, e.g. a map loaded by the server) and returns its index.
  // Throws c10::Error for a wrong rank, feature count or dtype.
  int64_t AddMap(torch::Tensor map);

  int64_t num_scenes() const { return static_cast<int64_t>(maps_.size()); }
  int64_t features() const { return options_.features; }
  // The parameter of scene i, [F, H_i, W_i]. Precondition: 0 <= i < num_scenes.
  const torch::Tensor& map(int64_t i) const { return maps_.at(i); }

  // PatchSelection over agents of different scenes: scene [N] int64,
  // centres [N, 2] float pixels -> [N, F, p, p]. Vectorised per scene (one
  // gather per distinct scene in `scene`), with PatchSelection's `stride`.
  // With detach = true the maps enter detached (no gradient reaches them: the
  // discriminator's read-only view).
  torch::Tensor Select(const torch::Tensor& scene, const torch::Tensor& centres,
                       int64_t patch_size, bool detach = false,
                       int64_t stride = 1) const;

  const ContextMapsOptions& options() const { return options_; }

 private:
  ContextMapsOptions options_;
  std::vector<torch::Tensor> maps_;
};
TORCH_MODULE(ContextMaps);

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_CONTEXT_MAPS_H_
