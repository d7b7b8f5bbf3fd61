// `dcm-train data render`: pictures a person checks alignment with.
#ifndef DCM_TRAINER_RENDER_DATA_H_
#define DCM_TRAINER_RENDER_DATA_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "maps/labels.h"
#include "trainer/dataset.h"
#include "trainer/evaluate.h"
#include "trainer/windows.h"

namespace dcm::trainer {

// Files written for one scene.
struct RenderedScene {
  std::string tracks_png;
  std::vector<std::string> label_pngs;
  // One line per label layer: positive/negative/unlabelled pixel counts.
  std::vector<std::string> label_stats;
};

// Writes into `out_dir`: `<scene>_tracks.png` (every track over the reference
// image, one colour per agent) and `<scene>_<type>.png` per label type
// (positive green, negative red, as the paper's Table II).
absl::StatusOr<RenderedScene> RenderScene(
    const SceneData& scene, const std::string& data_root,
    const maps::LabelOptions& label_options, const std::string& out_dir);

// Returns the label layers of `scene`, built from its description's sources
// at the reference image's size.
absl::StatusOr<maps::LabelLayers> BuildSceneLabels(
    const SceneData& scene, const std::string& data_root,
    const maps::LabelOptions& options);

// Writes `out_path`: `num_windows` windows of `windows` (evenly spaced) with
// every agent's observed past (blue), true future (red) and `model`'s
// predictions (green: `num_samples` samples as thin lines ending in a dot;
// one sample as a thick line) over the reference image, like the paper's
// Fig. 5. The image is scaled by 2 for readability.
absl::Status RenderExamplePredictions(WindowPredictor& model,
                                      const SceneData& scene,
                                      const std::string& data_root,
                                      const std::vector<Window>& windows,
                                      const WindowOptions& window_options,
                                      int num_windows,
                                      const std::string& out_path,
                                      int num_samples = 1);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_RENDER_DATA_H_
