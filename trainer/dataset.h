// A scene's trajectories in image pixels (the paper's units) with their world
// metres kept through the homography, loaded from a SceneSpec.
#ifndef DCM_TRAINER_DATASET_H_
#define DCM_TRAINER_DATASET_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry.h"
#include "common/homography.h"
#include "trainer/scene_spec.h"

namespace dcm::trainer {

// One agent's annotated positions, frame by frame.
struct Track {
  int64_t agent = 0;
  // Frame id -> position; frames are multiples of the scene's frame step
  // apart (a track may have gaps; windows never span one).
  std::map<int64_t, Point2> pixel;
  std::map<int64_t, Point2> world;
};

// A loaded scene. Immutable after loading.
struct SceneData {
  SceneSpec spec;
  Homography homography;
  int image_width = 0;
  int image_height = 0;
  // Sorted distinct frame ids that carry at least one annotation.
  std::vector<int64_t> frames;
  // Sorted by agent id.
  std::vector<Track> tracks;

  // Number of (frame, agent) annotations.
  int64_t NumAnnotations() const;
};

// Loads the scene described by `spec` from `data_root`: reads the
// annotations in their format, the homography and the reference image's
// size, and converts to pixels and metres. Errors name the file.
absl::StatusOr<SceneData> LoadScene(const SceneSpec& spec,
                                    const std::string& data_root);

// Loads every scene in `specs` (in order).
absl::StatusOr<std::vector<SceneData>> LoadScenes(
    const std::vector<SceneSpec>& specs, const std::string& data_root);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_DATASET_H_
