#include "trainer/windows.h"

#include <gtest/gtest.h>

namespace dcm::trainer {
namespace {

// A scene with frame step 10 whose agents are present on the given frame
// ranges [first, last] (inclusive, in frame ids).
SceneData MakeScene(const std::vector<std::pair<int64_t, int64_t>>& spans) {
  SceneData scene;
  scene.spec.frame_step = 10;
  std::set<int64_t> frames;
  int64_t id = 1;
  for (auto [first, last] : spans) {
    Track t;
    t.agent = id++;
    for (int64_t f = first; f <= last; f += 10) {
      t.pixel[f] = {static_cast<double>(f), static_cast<double>(t.agent)};
      t.world[f] = {f / 10.0, t.agent / 10.0};
      frames.insert(f);
    }
    scene.tracks.push_back(t);
  }
  scene.frames.assign(frames.begin(), frames.end());
  return scene;
}

TEST(WindowsTest, OnlyAgentsPresentInAllEighteenFramesAreKept) {
  // Agent 1: frames 0..190 (20 frames) -> windows starting at 0, 10, 20.
  // Agent 2: frames 100..260 (17 frames) -> never complete.
  const SceneData scene = MakeScene({{0, 190}, {100, 260}});
  const std::vector<Window> windows = MakeWindows(scene, {});
  ASSERT_EQ(windows.size(), 3u);
  EXPECT_EQ(windows[0].start_frame, 0);
  EXPECT_EQ(windows[2].start_frame, 20);
  for (const Window& w : windows) {
    ASSERT_EQ(w.agents.size(), 1u);
    EXPECT_EQ(w.agents[0].agent, 1);
    ASSERT_EQ(w.agents[0].pixel.size(), 18u);
    EXPECT_DOUBLE_EQ(w.agents[0].pixel[17].x, w.start_frame + 170.0);
    EXPECT_DOUBLE_EQ(w.agents[0].world[17].x, (w.start_frame + 170.0) / 10.0);
  }
  EXPECT_EQ(CountSamples(windows), 3);
}

TEST(WindowsTest, AWindowNeverSpansAGapInATrack) {
  SceneData scene = MakeScene({{0, 250}});
  scene.tracks[0].pixel.erase(100);
  scene.tracks[0].world.erase(100);
  // Remaining runs: 0..90 (10 frames) and 110..250 (15 frames): no window.
  EXPECT_TRUE(MakeWindows(scene, {}).empty());
}

TEST(WindowsTest, SeveralAgentsShareAWindow) {
  const SceneData scene = MakeScene({{0, 170}, {0, 180}, {10, 180}});
  const std::vector<Window> windows = MakeWindows(scene, {});
  ASSERT_EQ(windows.size(), 2u);
  EXPECT_EQ(windows[0].agents.size(), 2u);  // Agents 1 and 2 at start 0.
  EXPECT_EQ(windows[1].agents.size(), 2u);  // Agents 2 and 3 at start 10.
  EXPECT_EQ(CountSamples(windows), 4);
}

TEST(WindowsTest, SplitIsTemporalAndNoWindowCrossesABoundary) {
  // One agent over 100 frames (0..990): boundaries at frame index 60 and 70.
  const SceneData scene = MakeScene({{0, 990}});
  const WindowOptions options;
  std::vector<Window> windows = MakeWindows(scene, options);
  ASSERT_EQ(windows.size(), 83u);  // Starts 0..82.
  const SplitWindows split = SplitByTime(scene, windows, {}, options);
  EXPECT_EQ(split.end_index[0], 60);
  EXPECT_EQ(split.end_index[1], 70);
  // Train: starts 0..42 (last frame index 59). Val (10 frames) holds no window.
  // Test: frames 70..99 -> starts 70..82.
  EXPECT_EQ(split[Split::kTrain].size(), 43u);
  EXPECT_EQ(split[Split::kVal].size(), 0u);
  EXPECT_EQ(split[Split::kTest].size(), 13u);
  EXPECT_EQ(split.crossing, 83 - 43 - 13);
  for (const Window& w : split[Split::kTrain])
    EXPECT_LE(w.start_index + 17, 59);
  for (const Window& w : split[Split::kTest]) EXPECT_GE(w.start_index, 70);
}

}  // namespace
}  // namespace dcm::trainer
