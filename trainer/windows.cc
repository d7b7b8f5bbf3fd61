#include "trainer/windows.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <utility>

namespace dcm::trainer {

const char* SplitName(Split split) {
  switch (split) {
    case Split::kTrain:
      return "train";
    case Split::kVal:
      return "val";
    case Split::kTest:
      return "test";
  }
  return "?";
}

std::vector<Window> MakeWindows(const SceneData& scene,
                                const WindowOptions& options) {
  const int step = scene.spec.frame_step;
  const int len = options.seq_len();
  std::vector<Window> windows;
  for (size_t i = 0; i < scene.frames.size(); ++i) {
    const int64_t start = scene.frames[i];
    Window window;
    window.start_frame = start;
    window.start_index = static_cast<int>(i);
    for (const Track& track : scene.tracks) {
      auto it = track.pixel.find(start);
      if (it == track.pixel.end()) continue;
      AgentWindow agent;
      agent.agent = track.agent;
      agent.pixel.reserve(len);
      agent.world.reserve(len);
      // Track frames are ordered, so the next len entries must be exactly
      // start, start + step, ... for the agent to be present throughout.
      auto world_it = track.world.find(start);
      bool complete = true;
      for (int k = 0; k < len; ++k, ++it, ++world_it) {
        if (it == track.pixel.end() ||
            it->first != start + static_cast<int64_t>(k) * step) {
          complete = false;
          break;
        }
        agent.pixel.push_back(it->second);
        agent.world.push_back(world_it->second);
      }
      if (complete) window.agents.push_back(std::move(agent));
    }
    if (!window.agents.empty() &&
        static_cast<int>(window.agents.size()) >= options.min_agents) {
      windows.push_back(std::move(window));
    }
  }
  return windows;
}

namespace {

// Index of the first annotated frame >= `frame` in `scene`.
int FrameIndex(const SceneData& scene, int64_t frame) {
  return static_cast<int>(
      std::lower_bound(scene.frames.begin(), scene.frames.end(), frame) -
      scene.frames.begin());
}

// SplitByTime's placement for a scene read from several files.
void SplitBySegment(const SceneData& scene, int64_t span,
                    std::vector<Window> windows, SplitWindows* out) {
  std::array<bool, kNumSplits> seen = {false, false, false};
  for (const SceneSegment& seg : scene.segments) {
    const int s = static_cast<int>(seg.split);
    const int first = FrameIndex(scene, seg.first_frame);
    const int end = FrameIndex(scene, seg.last_frame + 1);
    out->first_index[s] =
        seen[s] ? std::min(out->first_index[s], first) : first;
    out->end_index[s] = seen[s] ? std::max(out->end_index[s], end) : end;
    seen[s] = true;
  }
  for (Window& w : windows) {
    const int64_t last_frame = w.start_frame + span;
    auto it = std::find_if(scene.segments.begin(), scene.segments.end(),
                           [&](const SceneSegment& seg) {
                             return w.start_frame >= seg.first_frame &&
                                    last_frame <= seg.last_frame;
                           });
    if (it == scene.segments.end()) {
      ++out->crossing;
    } else {
      out->windows[static_cast<int>(it->split)].push_back(std::move(w));
    }
  }
}

}  // namespace

SplitWindows SplitByTime(const SceneData& scene, std::vector<Window> windows,
                         const SplitOptions& options,
                         const WindowOptions& window_options) {
  const int n = static_cast<int>(scene.frames.size());
  SplitWindows out;
  const int64_t span = static_cast<int64_t>(window_options.seq_len() - 1) *
                       scene.spec.frame_step;
  if (!scene.segments.empty()) {
    SplitBySegment(scene, span, std::move(windows), &out);
  } else {
    const int train_end = static_cast<int>(std::floor(options.train * n));
    const int val_end =
        static_cast<int>(std::floor((options.train + options.val) * n));
    out.first_index = {0, train_end, val_end};
    out.end_index = {train_end, val_end, n};
    for (Window& w : windows) {
      const int64_t last_frame = w.start_frame + span;
      bool placed = false;
      for (int s = 0; s < kNumSplits; ++s) {
        if (out.first_index[s] >= out.end_index[s]) continue;
        const int64_t lo = scene.frames[out.first_index[s]];
        const int64_t hi = scene.frames[out.end_index[s] - 1];
        if (w.start_frame >= lo && last_frame <= hi) {
          out.windows[s].push_back(std::move(w));
          placed = true;
          break;
        }
      }
      if (!placed) ++out.crossing;
    }
  }
  if (options.disjoint_agents) {
    std::set<int64_t> judged;
    for (Split s : {Split::kVal, Split::kTest}) {
      for (const Window& w : out[s]) {
        for (const AgentWindow& a : w.agents) judged.insert(a.agent);
      }
    }
    std::vector<Window>& train = out.windows[static_cast<int>(Split::kTrain)];
    for (Window& w : train) {
      const size_t before = w.agents.size();
      w.agents.erase(std::remove_if(w.agents.begin(), w.agents.end(),
                                    [&](const AgentWindow& a) {
                                      return judged.count(a.agent) > 0;
                                    }),
                     w.agents.end());
      out.shared_removed += static_cast<int64_t>(before - w.agents.size());
    }
    const size_t train_before = train.size();
    train.erase(std::remove_if(train.begin(), train.end(),
                               [](const Window& w) { return w.agents.empty(); }),
                train.end());
    out.shared_dropped_windows = static_cast<int>(train_before - train.size());
  }
  return out;
}

int64_t CountSamples(const std::vector<Window>& windows) {
  int64_t n = 0;
  for (const Window& w : windows) n += static_cast<int64_t>(w.agents.size());
  return n;
}

SplitAgents CountSplitAgents(const SplitWindows& split) {
  std::array<std::set<int64_t>, kNumSplits> ids;
  for (int s = 0; s < kNumSplits; ++s) {
    for (const Window& w : split.windows[s]) {
      for (const AgentWindow& a : w.agents) ids[s].insert(a.agent);
    }
  }
  auto in_train = [&](Split s) {
    int64_t n = 0;
    for (int64_t id : ids[static_cast<int>(s)]) {
      n += ids[static_cast<int>(Split::kTrain)].count(id);
    }
    return n;
  };
  SplitAgents out;
  for (int s = 0; s < kNumSplits; ++s) {
    out.agents[s] = static_cast<int64_t>(ids[s].size());
  }
  out.val_in_train = in_train(Split::kVal);
  out.test_in_train = in_train(Split::kTest);
  return out;
}

}  // namespace dcm::trainer
