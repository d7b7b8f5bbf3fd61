// What the learned model trains on, per scene, prepared without LibTorch:
// the windows of each split, the per-scene coordinate scale, the reference
// image and the label layers as float arrays.
#ifndef DCM_TRAINER_TRAINING_DATA_H_
#define DCM_TRAINER_TRAINING_DATA_H_

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "maps/labels.h"
#include "trainer/dataset.h"
#include "trainer/windows.h"

namespace dcm::trainer {

struct SceneTrainingData {
  std::string name;
  int width = 0;
  int height = 0;
  // Windows by split (index = static_cast<int>(Split)).
  std::array<std::vector<Window>, kNumSplits> windows;
  // SplitOptions::disjoint_agents: training samples removed (SplitWindows).
  int64_t shared_removed = 0;
  // Pixels per normalised unit: the root-mean-square length of one step
  // (0.4 s) over the scene's training windows. The network sees
  // displacements divided by it, so scenes filmed at different scales look
  // alike to it, while the maps keep absolute pixels.
  double scale = 1.0;
  // The homography of the scene description mapping homogeneous pixels
  // (x = column, y = row, 1) to world metres, row-major; absent when the
  // description gives none. Published with the scene so that the server
  // accepts requests in metres.
  std::optional<std::array<double, 9>> world_from_pixel;
  // Reference image, [3][height][width], RGB in [0, 1].
  std::vector<float> image;
  // Label layers, [2][height][width] (walkable, obstacle), in {1, -1, 0}.
  std::vector<float> labels;
  // Fraction of pixels labelled in each layer.
  std::array<double, 2> labelled_fraction = {0, 0};
};

struct PrepareOptions {
  WindowOptions windows;
  SplitOptions splits;
  maps::LabelOptions labels;
};

// Prepares `scene` (loaded from `data_root`). FAILED_PRECONDITION if the
// scene has no training window.
absl::StatusOr<SceneTrainingData> PrepareScene(const SceneData& scene,
                                               const std::string& data_root,
                                               const PrepareOptions& options);

// The scene description's homography as world_from_pixel (homogeneous
// pixels x = column, y = row, 1 to world metres, row-major); nullopt when
// the description gives none.
std::optional<std::array<double, 9>> WorldFromPixelOf(const SceneData& scene);

// Returns the RMS step length (pixels) over the observed and predicted steps
// of `windows`; 1 if there are none.
double RmsStepLength(const std::vector<Window>& windows);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_TRAINING_DATA_H_
