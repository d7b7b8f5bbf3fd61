// What a prediction runs on: one consistent, immutable pair {weights vN,
// map vM} of one scene, shared by every request that uses it and freed when
// the last one lets go. No LibTorch in this header (the tensors hide behind
// LoadedWeights / LoadedMap, defined in engine.cc).
#ifndef DCM_SERVING_SERVABLE_H_
#define DCM_SERVING_SERVABLE_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/geometry.h"

namespace dcm::serving {

class LoadedWeights;  // generator + MapEncoder_R of one weights version
class LoadedMap;      // one scene's [F, H, W] map of one map version

// A scene as served: what the manifest of its map version says.
struct SceneInfo {
  std::string name;
  int64_t height = 0;  // reference image rows = map rows
  int64_t width = 0;
  // Pixels per normalised unit: the network sees displacements / scale.
  // For trained scenes this is the trainer's scale (the RMS length of one
  // 0.4 s step over the training windows, in pixels; not pixels per metre).
  double scale = 1.0;
  // Homography mapping homogeneous pixels (x = column, y = row, 1) to world
  // metres, row-major; absent when the scene was published without one
  // (then only pixel requests work).
  std::optional<std::array<double, 9>> world_from_pixel;
};

// Immutable once built; hold it through a shared_ptr<const Servable>.
// map is null only for weights without maps (use_maps = false).
struct Servable {
  SceneInfo scene;
  int64_t weights_version = 0;
  int64_t map_version = 0;
  // Sequence lengths of the weights' model config.
  int obs_len = 0;
  int pred_len = 0;
  std::shared_ptr<const LoadedWeights> weights;
  std::shared_ptr<const LoadedMap> map;
};

// One window to predict: the agents of one request, already validated and
// in pixels. observed[b] has servable->obs_len points, oldest first.
struct WindowInput {
  std::shared_ptr<const Servable> servable;
  std::vector<std::vector<Point2>> observed;
  int num_samples = 1;
  // 0 = fresh noise; otherwise deterministic for (seed, versions, input).
  uint64_t seed = 0;
  // > num_samples: draw this many samples per agent and return the
  // num_samples least off the map's walkable ground (engine.h,
  // WalkableGround; predictor::SelectOnGround). Otherwise no selection.
  int walkable_candidates = 0;
};

// samples[k][b] = pred_len points of agent b in sample k, pixels.
using WindowSamples = std::vector<std::vector<std::vector<Point2>>>;

// Where the time of one PredictWindows call went (seconds, wall clock).
struct PredictTiming {
  double inputs = 0.0;   // checks, input tensors, noise
  double model = 0.0;    // the generator's forward over every sample
  double outputs = 0.0;  // the result tensor to WindowSamples
};

}  // namespace dcm::serving

#endif  // DCM_SERVING_SERVABLE_H_
