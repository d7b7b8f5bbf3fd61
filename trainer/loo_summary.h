// `dcm-train data summary --protocol loo`: the leave-one-scene-out protocol's
// counts per test scene and split (the data README's table), the check of
// every recording's pixels on its walkable mask, and each test scene's map
// (reference image and pixel transform).
#ifndef DCM_TRAINER_LOO_SUMMARY_H_
#define DCM_TRAINER_LOO_SUMMARY_H_

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "trainer/commands.h"
#include "trainer/loo.h"

namespace dcm::trainer {

// One row of the data README's counts table.
struct LooSplitCounts {
  std::string scene;
  Split split = Split::kTrain;
  int64_t files = 0;
  // Rows of the files.
  int64_t lines = 0;
  // Social GAN's sequences (windows) and samples (agents in them).
  int64_t sequences = 0;
  int64_t samples = 0;
};

// Returns the three rows (train, val, test) of `scene` with `windows`
// (LooWindowOptions for the README's).
std::vector<LooSplitCounts> CountLooSplits(const LooScene& scene,
                                           const WindowOptions& windows);

// Where one whole recording (its _train and _val files) lands in its
// camera's image.
struct LooRecordingCheck {
  std::string recording;
  std::string camera;
  // As the description names them (relative to the image root).
  std::string reference_image;
  std::string walkable_mask;
  int64_t points = 0;
  double inside_image = 0.0;
  // Share of the points on pixels of value 1 of the walkable mask.
  double on_walkable = 0.0;
};

// Checks `recording` (a SceneData of LooScene::training) on its mask.
absl::StatusOr<LooRecordingCheck> CheckLooRecording(
    const SceneData& recording, const LooRecording& description,
    const std::string& image_root);

// A test scene's map: what MapEncoder_R reads and how its pixels relate to
// the metres of the files.
struct LooTestMap {
  std::string scene;
  std::string camera;
  // Relative to the image root.
  std::string reference_image;
  int image_width = 0;
  int image_height = 0;
  // E.g. "inverse of eth/H.txt, row first" or the world_from_pixel matrix.
  std::string pixel_transform;
  // Training recordings filmed by the same camera.
  std::vector<std::string> camera_in_training;
};
LooTestMap DescribeLooTestMap(const LooScene& scene);

struct LooSummary {
  std::vector<LooSplitCounts> splits;
  std::vector<LooRecordingCheck> recordings;
  std::vector<LooTestMap> maps;
};

// Formats the three tables as aligned text.
std::string FormatLooSummary(const LooSummary& summary);
nlohmann::json LooSummaryToJson(const LooSummary& summary);

// Returns the protocol's source from a command's scene selection: the
// image root defaults to <data_root>/../ethucy.
LooSource LooSourceOf(const SceneSelection& selection);

// Runs `data summary` for --protocol loo: loads every selected test scene
// (showing progress), prints the tables or the JSON.
absl::Status RunLooDataSummary(const DataSummaryOptions& options);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_LOO_SUMMARY_H_
