// Windows and splits exactly as the paper: 18 consecutive annotated frames
// (observe 10, predict 8), only agents present in all of them, every frame a
// possible start; a per-scene temporal split 60/10/30 in which no window
// crosses a boundary. The same code makes Social GAN's sequences for the
// leave-one-scene-out protocol (LooWindowOptions in trainer/loo.h: 8 + 12
// frames, at least 2 agents, splits by file).
#ifndef DCM_TRAINER_WINDOWS_H_
#define DCM_TRAINER_WINDOWS_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "common/geometry.h"
#include "trainer/dataset.h"

namespace dcm::trainer {

struct WindowOptions {
  // Observed steps (the paper's O).
  int obs_len = 10;
  // Predicted steps (the paper's P).
  int pred_len = 8;
  // A window with fewer agents present throughout is dropped. 1 = the
  // paper's rule; 2 = Social GAN's (min_ped = 1: "more than 1 pedestrian").
  int min_agents = 1;

  int seq_len() const { return obs_len + pred_len; }
};

// One agent's positions over a window: seq_len points, observed first.
struct AgentWindow {
  int64_t agent = 0;
  std::vector<Point2> pixel;
  std::vector<Point2> world;
};

// A window of seq_len frames starting at `start_frame`, with every agent that
// is present in all of them (at least WindowOptions::min_agents). The agents of
// a window are predicted together (social pooling sees them all).
struct Window {
  int64_t start_frame = 0;
  // Index of start_frame in SceneData::frames.
  int start_index = 0;
  std::vector<AgentWindow> agents;
};

// Returns every window of `scene`: for each annotated frame f, the frames
// f, f + step, ..., f + (seq_len - 1) * step, with the agents present at all
// of them; frames with fewer than min_agents such agents give no window.
std::vector<Window> MakeWindows(const SceneData& scene,
                                const WindowOptions& options);

// (Split and kNumSplits are in trainer/dataset.h.) Returns "train", "val" or
// "test".
const char* SplitName(Split split);

struct SplitOptions {
  // Fractions of a scene's annotated frames, in time order.
  double train = 0.6;
  double val = 0.1;
  // The test split is the rest.
  // Remove from the training windows every agent who also appears in a
  // validation or test window (a window left without agents is dropped), so
  // that no pedestrian is both learned from and judged. The time split alone
  // does not ensure it: a pedestrian walking across the train/val boundary
  // has windows on both sides (on ETH/UCY ~1/3 of the validation
  // pedestrians, docs/training.md), which rewards models that memorise
  // training tracks at model selection. The removed agents are also gone as
  // neighbours in those training windows; validation and test are unchanged.
  bool disjoint_agents = false;
};

// A scene's windows assigned to the temporal splits. Split s covers the
// annotated frames with index in [first_index[s], end_index[s]); a window
// belongs to a split only if all its frames lie inside; windows that cross a
// boundary are counted in `crossing` and used nowhere. A scene read from
// several files (SceneData::segments) is split by file instead: a window
// belongs to the split of the file that holds all its frames, and
// [first_index, end_index) spans that split's files.
struct SplitWindows {
  std::array<std::vector<Window>, kNumSplits> windows;
  std::array<int, kNumSplits> first_index = {0, 0, 0};
  std::array<int, kNumSplits> end_index = {0, 0, 0};
  int crossing = 0;
  // SplitOptions::disjoint_agents: agent windows (samples) removed from the
  // training split, and training windows dropped because none was left.
  int64_t shared_removed = 0;
  int shared_dropped_windows = 0;

  const std::vector<Window>& operator[](Split s) const {
    return windows[static_cast<int>(s)];
  }
};

// Splits `windows` (from MakeWindows on `scene`) on time. The boundaries are
// floor(train * N) and floor((train + val) * N) for N annotated frames. For a
// scene with segments the fractions are unused and each window goes to its
// file's split.
SplitWindows SplitByTime(const SceneData& scene, std::vector<Window> windows,
                         const SplitOptions& options,
                         const WindowOptions& window_options);

// Total number of agent windows ("samples").
int64_t CountSamples(const std::vector<Window>& windows);

// Distinct agents with at least one window in each split, and how many of
// the validation and test agents also have a training window (the leak that
// SplitOptions::disjoint_agents removes; 0 after it).
struct SplitAgents {
  std::array<int64_t, kNumSplits> agents = {0, 0, 0};
  int64_t val_in_train = 0;
  int64_t test_in_train = 0;
};
SplitAgents CountSplitAgents(const SplitWindows& split);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_WINDOWS_H_
