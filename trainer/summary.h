// Per-scene dataset statistics: `dcm-train data summary`.
#ifndef DCM_TRAINER_SUMMARY_H_
#define DCM_TRAINER_SUMMARY_H_

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "trainer/dataset.h"
#include "trainer/windows.h"

namespace dcm::trainer {

struct SceneSummary {
  std::string name;
  int64_t pedestrians = 0;
  int64_t annotated_frames = 0;
  int64_t annotations = 0;
  // Consecutive annotated frames further apart than the frame step (pauses).
  int64_t frame_gaps = 0;
  int64_t windows = 0;
  int64_t samples = 0;
  std::array<int64_t, kNumSplits> split_windows = {0, 0, 0};
  std::array<int64_t, kNumSplits> split_samples = {0, 0, 0};
  // Windows that cross a split boundary and are used nowhere.
  int64_t crossing_windows = 0;
  // Distinct pedestrians per split, and validation / test pedestrians who
  // also have training windows (CountSplitAgents).
  SplitAgents split_agents;
  // Fraction of pixel positions inside the image.
  double inside_image = 0.0;
};

// Returns the share of `scene`'s pixel positions inside its image (0 if it
// has none).
double InsideImageFraction(const SceneData& scene);

// Returns the share of `scene`'s pixel positions whose pixel of the mask at
// `mask_path` (read as 8-bit grey) equals `value`; positions outside the mask
// count as off it. NOT_FOUND names a mask that cannot be read.
absl::StatusOr<double> OnMaskFraction(const SceneData& scene,
                                      const std::string& mask_path, int value);

// Computes the summary of one scene.
SceneSummary Summarize(const SceneData& scene,
                       const WindowOptions& window_options,
                       const SplitOptions& split_options);

// Formats summaries as an aligned text table.
std::string FormatSummaryTable(const std::vector<SceneSummary>& summaries);

// Prints `table` to stdout and writes `json` to `json_path`; with
// `json_path` "-" prints the JSON instead of the table (data summary's
// --json).
absl::Status PrintSummary(const std::string& table, const nlohmann::json& json,
                          const std::string& json_path);

// Returns the summaries as JSON ({"scenes": [...]}).
nlohmann::json SummaryToJson(const std::vector<SceneSummary>& summaries);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_SUMMARY_H_
