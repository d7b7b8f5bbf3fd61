// Checks, on generated data only, that the location-specific rules of the
// synthetic scene really hold (and vanish when switched off).
#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

#include "gtest/gtest.h"
#include "synth/synth.h"

namespace dcm::synth {
namespace {

Scene MakeScene(const Options& options) {
  absl::StatusOr<Scene> scene = Generate(options);
  EXPECT_TRUE(scene.ok()) << scene.status();
  return *std::move(scene);
}

const Scene& DefaultScene() {
  static const Scene* const scene = new Scene(MakeScene(Options{}));
  return *scene;
}

Scene SceneWith(void (*change)(Behaviours&)) {
  Options options;
  change(options.behaviours);
  return MakeScene(options);
}

PixelBox Grow(const PixelBox& b, double dx, double dy) {
  return {b.x0 - dx, b.y0 - dy, b.x1 + dx, b.y1 + dy};
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? NAN : v[v.size() / 2];
}

// Net row displacement of each track while inside the corridor (tracks with
// at least two points there).
std::vector<double> CorridorDisplacements(const Scene& scene) {
  const PixelBox& c = scene.landmarks.corridor;
  std::vector<double> out;
  for (const Track& t : scene.tracks) {
    std::vector<double> rows;
    for (Point2 p : t.pixel) {
      if (c.Contains(p)) rows.push_back(p.y);
    }
    if (rows.size() >= 2) out.push_back(rows.back() - rows.front());
  }
  return out;
}

// Per track: mean speed in the slow zone over mean speed elsewhere on the
// pavement, away from the zone's edges (where agents change speed).
std::vector<double> SlowZoneSpeedRatios(const Scene& scene) {
  const double ppm = scene.options.pixels_per_metre,
               dt = scene.options.seconds_per_step;
  const PixelBox inside = Grow(scene.landmarks.slow_zone, -0.6 * ppm, 0);
  const PixelBox near = Grow(scene.landmarks.slow_zone, 2.0 * ppm, 0);
  std::vector<double> ratios;
  for (const Track& t : scene.tracks) {
    double in_sum = 0, out_sum = 0;
    int in_n = 0, out_n = 0;
    for (size_t i = 0; i + 1 < t.pixel.size(); ++i) {
      const Point2 a = t.pixel[i], b = t.pixel[i + 1];
      const double speed = Distance(t.world[i], t.world[i + 1]) / dt;
      if (inside.Contains(a) && inside.Contains(b)) {
        in_sum += speed;
        ++in_n;
      } else if (scene.landmarks.pavement.Contains(a) &&
                 scene.landmarks.pavement.Contains(b) && !near.Contains(a) &&
                 !near.Contains(b)) {
        out_sum += speed;
        ++out_n;
      }
    }
    if (in_n >= 2 && out_n >= 2)
      ratios.push_back((in_sum / in_n) / (out_sum / out_n));
  }
  return ratios;
}

// Row of every crossing of the kiosk's column inside the plaza, minus the
// kiosk centre's row (positive = passed below it, i.e. on the south side).
std::vector<double> KioskCrossings(const Scene& scene) {
  const Point2 k = scene.landmarks.kiosk_centre;
  std::vector<double> out;
  for (const Track& t : scene.tracks) {
    for (size_t i = 0; i + 1 < t.pixel.size(); ++i) {
      const Point2 a = t.pixel[i], b = t.pixel[i + 1];
      if ((a.x - k.x) * (b.x - k.x) > 0 || a.x == b.x) continue;
      const double row = a.y + (b.y - a.y) * (k.x - a.x) / (b.x - a.x);
      if (row > scene.landmarks.plaza.y0) out.push_back(row - k.y);
    }
  }
  return out;
}

// Of the agents that walk along the pavement past the doorway (not starting
// at it, and not cut off by the end of the scene), the fraction that end in
// the doorway. Writes how many passed to `*passers`.
double DoorwayEntryFraction(const Scene& scene, int* passers) {
  const PixelBox& door = scene.landmarks.doorway;
  const PixelBox at_door =
      Grow(door, 0.2 * scene.options.pixels_per_metre, 0.5);
  const PixelBox front{door.x0, scene.landmarks.pavement.y0, door.x1,
                       scene.landmarks.pavement.y1};
  int passed = 0, entered = 0;
  for (const Track& t : scene.tracks) {
    if (at_door.Contains(t.pixel.front()) ||
        t.last_frame() == scene.options.num_frames - 1) {
      continue;
    }
    if (std::none_of(t.pixel.begin(), t.pixel.end(),
                     [&](Point2 p) { return front.Contains(p); })) {
      continue;
    }
    ++passed;
    if (at_door.Contains(t.pixel.back())) ++entered;
  }
  *passers = passed;
  return passed > 0 ? static_cast<double>(entered) / passed : 0;
}

// Fraction of (frame, agent pair) co-occurrences closer than `metres`.
double CloseEncounterRate(const Scene& scene, double metres) {
  std::map<int, std::vector<Point2>> by_frame;
  for (const Track& t : scene.tracks) {
    for (size_t i = 0; i < t.world.size(); ++i)
      by_frame[t.first_frame + i].push_back(t.world[i]);
  }
  long pairs = 0, close = 0;
  for (const auto& [frame, points] : by_frame) {
    for (size_t i = 0; i < points.size(); ++i) {
      for (size_t j = i + 1; j < points.size(); ++j) {
        ++pairs;
        if (Distance(points[i], points[j]) < metres) ++close;
      }
    }
  }
  return pairs > 0 ? static_cast<double>(close) / pairs : 0;
}

TEST(SynthSceneTest, DefaultSceneHasEnoughTraffic) {
  const Scene& scene = DefaultScene();
  const WindowCounts counts = CountWindows(scene);
  long points = 0;
  for (const Track& t : scene.tracks) points += t.pixel.size();
  EXPECT_GE(scene.tracks.size(), 300u);
  EXPECT_GE(counts.samples, 3000);
  // Real scenes have 52-97% of their windows non-empty.
  EXPECT_GE(counts.windows, 0.85 * (scene.options.num_frames - 17));
  EXPECT_GE(static_cast<double>(points) / scene.options.num_frames, 4.0)
      << "agents per frame";
}

TEST(SynthSceneTest, TracksAreContiguousAndOrdered) {
  const Scene& scene = DefaultScene();
  for (size_t i = 0; i < scene.tracks.size(); ++i) {
    const Track& t = scene.tracks[i];
    EXPECT_EQ(t.id, static_cast<int>(i) + 1);
    if (i > 0) EXPECT_GE(t.first_frame, scene.tracks[i - 1].first_frame);
    ASSERT_FALSE(t.pixel.empty());
    EXPECT_EQ(t.pixel.size(), t.world.size());
    EXPECT_GE(t.first_frame, 0);
    EXPECT_LT(t.last_frame(), scene.options.num_frames);
  }
}

TEST(SynthSceneTest, EveryAnnotatedFrameHasAnAgent) {
  const Scene& scene = DefaultScene();
  std::vector<int> present(scene.options.num_frames, 0);
  for (const Track& t : scene.tracks) {
    for (int f = t.first_frame; f <= t.last_frame(); ++f) ++present[f];
  }
  EXPECT_EQ(std::count(present.begin(), present.end(), 0), 0);
}

TEST(SynthSceneTest, AgentsEnterAndLeaveOnlyAtBordersOrTheDoorway) {
  const Scene& scene = DefaultScene();
  const double m = scene.options.pixels_per_metre;  // one metre, in pixels
  const PixelBox door = Grow(scene.landmarks.doorway, 0, 0.5 * m);
  auto at_exit = [&](Point2 p) {
    return p.x < m || p.y < m || p.x > scene.options.width - 1 - m ||
           p.y > scene.options.height - 1 - m || door.Contains(p);
  };
  for (const Track& t : scene.tracks) {
    if (t.first_frame > 0)
      EXPECT_TRUE(at_exit(t.pixel.front())) << "track " << t.id;
    if (t.last_frame() < scene.options.num_frames - 1) {
      EXPECT_TRUE(at_exit(t.pixel.back())) << "track " << t.id;
    }
  }
}

TEST(SynthSceneTest, TracksStayOnWalkablePixels) {
  for (const Options& options :
       {Options{},
        Options{.seed = 5, .width = 400, .height = 300, .pixels_per_metre = 25},
        Options{.seed = 9, .width = 480, .height = 240, .num_frames = 800}}) {
    const Scene scene = MakeScene(options);
    long total = 0, walkable = 0;
    for (const Track& t : scene.tracks) {
      for (Point2 p : t.pixel) {
        const int c = static_cast<int>(std::lround(p.x)),
                  r = static_cast<int>(std::lround(p.y));
        ASSERT_TRUE(c >= 0 && c < options.width && r >= 0 && r < options.height)
            << "track " << t.id << " leaves the image at " << p.x << "," << p.y;
        ++total;
        walkable += scene.walkable.at<uint8_t>(r, c) == 1;
      }
    }
    EXPECT_GE(static_cast<double>(walkable) / total, 0.99)
        << options.width << "x" << options.height;
  }
}

TEST(SynthSceneTest, CorridorIsWalkedUpwardsOnly) {
  const std::vector<double> d = CorridorDisplacements(DefaultScene());
  ASSERT_GE(d.size(), 20u);
  for (double dy : d)
    EXPECT_LT(dy, 0) << "an agent walked down the one-way corridor";
}

TEST(SynthSceneTest, CorridorIsWalkedBothWaysWhenTheRuleIsOff) {
  const std::vector<double> d = CorridorDisplacements(
      SceneWith([](Behaviours& b) { b.one_way_corridor = false; }));
  EXPECT_GE(std::count_if(d.begin(), d.end(), [](double dy) { return dy > 0; }),
            5);
}

TEST(SynthSceneTest, EveryoneSlowsDownInTheSlowZone) {
  const std::vector<double> ratios = SlowZoneSpeedRatios(DefaultScene());
  ASSERT_GE(ratios.size(), 30u);
  EXPECT_LT(Median(ratios), 0.55);
  const double slowed = std::count_if(ratios.begin(), ratios.end(),
                                      [](double r) { return r < 0.7; });
  EXPECT_GE(slowed / ratios.size(), 0.9);
}

TEST(SynthSceneTest, NobodySlowsDownWhenTheSlowZoneIsOff) {
  const std::vector<double> ratios = SlowZoneSpeedRatios(
      SceneWith([](Behaviours& b) { b.slow_zone = false; }));
  ASSERT_GE(ratios.size(), 30u);
  EXPECT_GT(Median(ratios), 0.85);
}

TEST(SynthSceneTest, WalkingSpeedIsAboutOnePointThreeMetresPerSecond) {
  const Scene& scene = DefaultScene();
  std::vector<double> speeds;
  const PixelBox near_zone =
      Grow(scene.landmarks.slow_zone, 2.0 * scene.options.pixels_per_metre, 0);
  for (const Track& t : scene.tracks) {
    for (size_t i = 0; i + 1 < t.pixel.size(); ++i) {
      if (near_zone.Contains(t.pixel[i])) continue;
      speeds.push_back(Distance(t.world[i], t.world[i + 1]) /
                       scene.options.seconds_per_step);
    }
  }
  EXPECT_NEAR(Median(speeds), 1.3, 0.15);
}

TEST(SynthSceneTest, KioskIsPassedOnItsSouthSide) {
  const std::vector<double> rows = KioskCrossings(DefaultScene());
  ASSERT_GE(rows.size(), 50u);
  const double south =
      std::count_if(rows.begin(), rows.end(), [](double r) { return r > 0; });
  EXPECT_GE(south / rows.size(), 0.97);
}

TEST(SynthSceneTest, KioskIsPassedOnBothSidesWhenTheRuleIsOff) {
  const std::vector<double> rows =
      KioskCrossings(SceneWith([](Behaviours& b) { b.kiosk_south = false; }));
  ASSERT_GE(rows.size(), 50u);
  const double north =
      std::count_if(rows.begin(), rows.end(), [](double r) { return r < 0; });
  EXPECT_GE(north / rows.size(), 0.2);
}

TEST(SynthSceneTest, MostAgentsPassingTheDoorwayTurnIn) {
  int passers = 0;
  const double fraction = DoorwayEntryFraction(DefaultScene(), &passers);
  ASSERT_GE(passers, 50);
  EXPECT_GE(fraction, 0.7);
}

TEST(SynthSceneTest, FewAgentsTurnInWhenTheDoorwayRuleIsOff) {
  int passers = 0;
  const double fraction = DoorwayEntryFraction(
      SceneWith([](Behaviours& b) { b.doorway = false; }), &passers);
  ASSERT_GE(passers, 50);
  EXPECT_LE(fraction, 0.45);
}

TEST(SynthSceneTest, SocialForceKeepsAgentsApart) {
  const double with = CloseEncounterRate(DefaultScene(), 0.4);
  const double without = CloseEncounterRate(
      SceneWith([](Behaviours& b) { b.social = false; }), 0.4);
  EXPECT_GT(without, 0);
  EXPECT_LT(with, 0.5 * without);
}

TEST(SynthSceneTest, SameSeedSameTracksOtherSeedOtherTracks) {
  const Scene a = MakeScene(Options{.seed = 3, .num_frames = 300});
  const Scene b = MakeScene(Options{.seed = 3, .num_frames = 300});
  const Scene c = MakeScene(Options{.seed = 4, .num_frames = 300});
  ASSERT_EQ(a.tracks.size(), b.tracks.size());
  for (size_t i = 0; i < a.tracks.size(); ++i) {
    ASSERT_EQ(a.tracks[i].world, b.tracks[i].world);
  }
  EXPECT_TRUE(a.tracks.size() != c.tracks.size() ||
              a.tracks[0].world != c.tracks[0].world);
}

TEST(SynthSceneTest, RejectsInvalidOptions) {
  auto code = [](Options o) { return Generate(o).status().code(); };
  EXPECT_EQ(code(Options{.name = ""}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Options{.name = "../x"}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Options{.width = 100}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Options{.pixels_per_metre = 0}),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Options{.num_frames = 0}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Options{.spawn_rate = -1}),
            absl::StatusCode::kInvalidArgument);
  Options bad_probability;
  bad_probability.behaviours.door_turn_probability = 1.5;
  EXPECT_EQ(code(bad_probability), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dcm::synth
