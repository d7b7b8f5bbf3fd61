// A scene's trajectories in image pixels (the paper's units) with their world
// metres kept through the homography, loaded from a SceneSpec: from one
// annotation file (the paper's protocol, split on time) or from several files
// that are each wholly one split (the leave-one-scene-out layout,
// trainer/loo.h).
#ifndef DCM_TRAINER_DATASET_H_
#define DCM_TRAINER_DATASET_H_

#include <cstdint>
#include <map>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry.h"
#include "common/homography.h"
#include "trainer/scene_spec.h"

namespace dcm::trainer {

enum class Split { kTrain = 0, kVal = 1, kTest = 2 };
inline constexpr int kNumSplits = 3;

// One agent's annotated positions, frame by frame.
struct Track {
  int64_t agent = 0;
  // Frame id -> position; frames are multiples of the scene's frame step
  // apart (a track may have gaps; windows never span one).
  std::map<int64_t, Point2> pixel;
  std::map<int64_t, Point2> world;
};

// The frames of a scene read from one file that belongs wholly to one split
// (LoadSceneFiles), after the file's frame shift.
struct SceneSegment {
  std::string file;
  Split split = Split::kTrain;
  int64_t first_frame = 0;
  int64_t last_frame = 0;
  // Rows of the file (annotations).
  int64_t rows = 0;
  // Added to the file's frame and pedestrian ids (0 unless the file's frames
  // overlap an earlier file's: LoadSceneFiles).
  int64_t frame_shift = 0;
  int64_t agent_shift = 0;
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
  // Empty for a scene read from one file (SplitByTime splits it on time);
  // otherwise its files in frame order, each wholly one split.
  std::vector<SceneSegment> segments;

  // Number of (frame, agent) annotations.
  int64_t NumAnnotations() const;
};

// Loads the scene described by `spec` from `data_root`: reads the
// annotations in their format, the homography and the reference image's
// size, and converts to pixels and metres. Errors name the file.
absl::StatusOr<SceneData> LoadScene(const SceneSpec& spec,
                                    const std::string& data_root);

// One annotation file of a scene read from several (LoadSceneFiles).
struct SceneFile {
  // Opened as given (not resolved against a data root).
  std::string path;
  Split split = Split::kTrain;
};

struct SceneFilesOptions {
  // Round every coordinate read from the files to this many decimals (as
  // numpy.around: half to even), before the pixel conversion; < 0 = keep the
  // file's digits. Social GAN's loader rounds to 4.
  int round_decimals = -1;
};

// Loads the scene of `spec` (its format, homography, reference image) from
// `files` instead of spec.annotations, one SceneSegment per file in the
// given order. Windows never join files: a file whose first frame is not
// after the previous file's last frame (another recording of the same
// camera) has its frame ids shifted to start 100 frame steps after it, and
// its pedestrian ids shifted past every earlier id. A file that continues
// the previous one in time (X_train.txt then X_val.txt) keeps its ids, so a
// pedestrian walking across the boundary stays one agent. Errors name the
// file (and line).
absl::StatusOr<SceneData> LoadSceneFiles(const SceneSpec& spec,
                                         const std::vector<SceneFile>& files,
                                         const std::string& data_root,
                                         const SceneFilesOptions& options);

// Reads the image at `path` with cv::imread's `flags`. NOT_FOUND if it
// cannot be read, INVALID_ARGUMENT if OpenCV fails to decode it; both name
// the file.
absl::StatusOr<cv::Mat> ReadImage(const std::string& path, int flags);

// Loads every scene in `specs` (in order).
absl::StatusOr<std::vector<SceneData>> LoadScenes(
    const std::vector<SceneSpec>& specs, const std::string& data_root);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_DATASET_H_
