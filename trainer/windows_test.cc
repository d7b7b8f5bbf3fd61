#include "trainer/windows.h"

#include <gtest/gtest.h>

#include <set>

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

// A scene of pedestrians walking across the split boundaries. Frames
// 0..2990 (300): training ends at index 180 (frame 1800),
// validation at 210 (frame 2100). Agent 1 stays in training (0..600);
// agent 2 walks into validation (1000..2090); agent 3 stays in training
// beside agent 2 (1200..1500); agent 4 crosses into test (1600..2400);
// agent 5 is in test only (2300..2990). Agents 6-9 are too short for any
// window and only fill the frames 610..990.
SceneData BoundaryWalkersScene() {
  return MakeScene({{0, 600},
                    {1000, 2090},
                    {1200, 1500},
                    {1600, 2400},
                    {2300, 2990},
                    {610, 700},
                    {710, 800},
                    {810, 900},
                    {910, 990}});
}

// disjoint_agents removes from the training windows exactly the
// pedestrians who are also judged (validation or test), drops the windows
// left empty, and leaves the other splits as they were.
TEST(WindowsTest, DisjointAgentsRemovesJudgedPedestriansFromTraining) {
  const SceneData scene = BoundaryWalkersScene();
  ASSERT_EQ(scene.frames.size(), 300u);
  const WindowOptions options;
  const std::vector<Window> windows = MakeWindows(scene, options);
  const SplitWindows plain = SplitByTime(scene, windows, {}, options);
  SplitOptions disjoint;
  disjoint.disjoint_agents = true;
  const SplitWindows split = SplitByTime(scene, windows, disjoint, options);

  auto agents_of = [](const std::vector<Window>& ws) {
    std::set<int64_t> ids;
    for (const Window& w : ws)
      for (const AgentWindow& a : w.agents) ids.insert(a.agent);
    return ids;
  };
  ASSERT_EQ(agents_of(plain[Split::kTrain]), (std::set<int64_t>{1, 2, 3, 4}));
  ASSERT_EQ(agents_of(plain[Split::kVal]), (std::set<int64_t>{2, 4}));
  ASSERT_EQ(agents_of(plain[Split::kTest]), (std::set<int64_t>{4, 5}));
  // Agents 2 and 4 are judged, so they go; 1 and 3 stay with all their
  // windows: starts 0..430 (44) and 1200..1330 (14).
  EXPECT_EQ(agents_of(split[Split::kTrain]), (std::set<int64_t>{1, 3}));
  EXPECT_EQ(CountSamples(split[Split::kTrain]), 44 + 14);
  // Agent 2's training windows start 1000..1620 (63), agent 4's 1600..1620
  // (3); the windows of 2 (and 4) without agent 3 are dropped.
  EXPECT_EQ(split.shared_removed, 63 + 3);
  EXPECT_EQ(CountSamples(plain[Split::kTrain]), 44 + 14 + 63 + 3);
  EXPECT_EQ(split[Split::kTrain].size(), plain[Split::kTrain].size() -
                                             split.shared_dropped_windows);
  EXPECT_EQ(split.shared_dropped_windows, 63 - 14);
  EXPECT_EQ(split[Split::kVal].size(), plain[Split::kVal].size());
  EXPECT_EQ(CountSamples(split[Split::kVal]), CountSamples(plain[Split::kVal]));
  EXPECT_EQ(CountSamples(split[Split::kTest]),
            CountSamples(plain[Split::kTest]));
  EXPECT_EQ(plain.shared_removed, 0);
}

TEST(WindowsTest, CountsPedestriansSharedBetweenSplits) {
  const SceneData scene = BoundaryWalkersScene();
  const WindowOptions options;
  const std::vector<Window> windows = MakeWindows(scene, options);
  // Training {1, 2, 3, 4}, validation {2, 4}, test {4, 5}.
  const SplitAgents plain =
      CountSplitAgents(SplitByTime(scene, windows, {}, options));
  EXPECT_EQ(plain.agents, (std::array<int64_t, kNumSplits>{4, 2, 2}));
  EXPECT_EQ(plain.val_in_train, 2);
  EXPECT_EQ(plain.test_in_train, 1);
  SplitOptions disjoint;
  disjoint.disjoint_agents = true;
  const SplitAgents split =
      CountSplitAgents(SplitByTime(scene, windows, disjoint, options));
  EXPECT_EQ(split.agents, (std::array<int64_t, kNumSplits>{2, 2, 2}));
  EXPECT_EQ(split.val_in_train, 0);
  EXPECT_EQ(split.test_in_train, 0);
}

}  // namespace
}  // namespace dcm::trainer
