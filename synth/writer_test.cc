// Checks the files WriteScene produces against the on-disk contract
// (docs/synthetic.md), reading them back with the project's own helpers.
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "common/file.h"
#include "common/homography.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "synth/synth.h"

namespace dcm::synth {
namespace {

namespace fs = std::filesystem;

// Returns a fresh, empty directory for one test.
std::string FreshDir(const std::string& name) {
  const fs::path dir = fs::path(::testing::TempDir()) / ("synth_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

std::string Read(const std::string& path) {
  absl::StatusOr<std::string> s = ReadFileToString(path);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : "";
}

// Returns relative path -> content of every file under `dir`.
std::map<std::string, std::string> ReadTree(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file())
      files[fs::relative(e.path(), dir).string()] = Read(e.path().string());
  }
  return files;
}

struct ObsmatRow {
  double frame, ped, x, z, y, vx, vz, vy;
};

std::vector<ObsmatRow> ParseObsmat(const std::string& text) {
  std::vector<ObsmatRow> rows;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    std::istringstream fields(line);
    ObsmatRow r;
    std::string extra;
    EXPECT_TRUE(fields >> r.frame >> r.ped >> r.x >> r.z >> r.y >> r.vx >>
                r.vz >> r.vy)
        << line;
    EXPECT_FALSE(fields >> extra) << "more than 8 columns: " << line;
    rows.push_back(r);
  }
  return rows;
}

Options SmallOptions(uint64_t seed = 1) {
  return Options{.seed = seed, .num_frames = 400};
}

TEST(SynthWriterTest, WritesTheFilesAndScenesJsonOfTheContract) {
  const std::string out = FreshDir("contract");
  ASSERT_TRUE(WriteScene(SmallOptions(), out).ok());
  for (const char* f :
       {"obsmat.txt", "H.txt", "reference.png", "walkable.png", "map.png"}) {
    EXPECT_TRUE(fs::exists(out + "/synth/" + f)) << f;
  }
  const nlohmann::json expected = nlohmann::json::parse(R"({"scenes": [{
      "name": "synth", "format": "ewap", "annotations": "synth/obsmat.txt",
      "homography": {"file": "synth/H.txt", "pixel_order": "row_col"},
      "reference_image": "synth/reference.png", "frame_step": 10, "seconds_per_step": 0.4,
      "labels": {"walkable": [{"mask": "synth/walkable.png", "positive": [1], "negative": [0]}],
                 "obstacle": [{"mask": "synth/map.png", "positive": "nonzero"},
                              {"mask": "synth/walkable.png", "negative": [1]}]}}]})");
  EXPECT_EQ(nlohmann::json::parse(Read(out + "/scenes.json")), expected);
}

TEST(SynthWriterTest, ObsmatIsSortedContiguousAndMatchesTheTracks) {
  const std::string out = FreshDir("obsmat");
  absl::StatusOr<Scene> scene = Generate(SmallOptions());
  ASSERT_TRUE(scene.ok());
  ASSERT_TRUE(WriteScene(*scene, out).ok());
  const std::vector<ObsmatRow> rows =
      ParseObsmat(Read(out + "/synth/obsmat.txt"));
  size_t points = 0;
  for (const Track& t : scene->tracks) points += t.world.size();
  ASSERT_EQ(rows.size(), points);
  std::map<int, std::vector<const ObsmatRow*>> by_ped;
  for (size_t i = 0; i < rows.size(); ++i) {
    const ObsmatRow& r = rows[i];
    EXPECT_EQ(r.z, 0);
    EXPECT_EQ(r.vz, 0);
    EXPECT_EQ(static_cast<int>(r.frame) % 10, 0);
    if (i > 0) {
      const ObsmatRow& p = rows[i - 1];
      ASSERT_TRUE(p.frame < r.frame || (p.frame == r.frame && p.ped < r.ped))
          << "row " << i;
    }
    by_ped[static_cast<int>(r.ped)].push_back(&r);
  }
  for (const Track& t : scene->tracks) {
    const std::vector<const ObsmatRow*>& mine = by_ped[t.id];
    ASSERT_EQ(mine.size(), t.world.size()) << "ped " << t.id;
    for (size_t i = 0; i < mine.size(); ++i) {
      EXPECT_EQ(mine[i]->frame, 10.0 * (t.first_frame + i))
          << "gap in ped " << t.id;
      EXPECT_EQ(mine[i]->x, t.world[i].x);
      EXPECT_EQ(mine[i]->y, t.world[i].y);
      if (i > 0 && i + 1 < mine.size()) {
        EXPECT_NEAR(mine[i]->vx, (t.world[i + 1].x - t.world[i - 1].x) / 0.8,
                    1e-6);
      }
    }
  }
}

TEST(SynthWriterTest, WorldCoordinatesMapToPixelsThroughHFile) {
  const std::string out = FreshDir("homography");
  absl::StatusOr<Scene> scene = Generate(SmallOptions());
  ASSERT_TRUE(scene.ok());
  ASSERT_TRUE(WriteScene(*scene, out).ok());
  absl::StatusOr<Homography> h =
      Homography::ReadFile(out + "/synth/H.txt", PixelOrder::kRowCol);
  ASSERT_TRUE(h.ok()) << h.status();
  // 20 pixels are one metre, in both directions.
  EXPECT_NEAR(Distance(h->PixelToWorld({0, 0}), h->PixelToWorld({20, 0})), 1.0,
              1e-9);
  EXPECT_NEAR(Distance(h->PixelToWorld({0, 0}), h->PixelToWorld({0, 20})), 1.0,
              1e-9);
  std::map<int, const Track*> tracks;
  for (const Track& t : scene->tracks) tracks[t.id] = &t;
  for (const ObsmatRow& r : ParseObsmat(Read(out + "/synth/obsmat.txt"))) {
    const Track& t = *tracks.at(static_cast<int>(r.ped));
    const Point2 expected =
        t.pixel[static_cast<int>(r.frame) / 10 - t.first_frame];
    const Point2 got = h->WorldToPixel({r.x, r.y});
    ASSERT_NEAR(got.x, expected.x, 1e-3);
    ASSERT_NEAR(got.y, expected.y, 1e-3);
  }
}

TEST(SynthWriterTest, PngsHoldTheSceneImagesAndMasks) {
  const std::string out = FreshDir("pngs");
  absl::StatusOr<Scene> scene = Generate(SmallOptions());
  ASSERT_TRUE(scene.ok());
  ASSERT_TRUE(WriteScene(*scene, out).ok());
  const cv::Mat reference =
      cv::imread(out + "/synth/reference.png", cv::IMREAD_UNCHANGED);
  const cv::Mat walkable =
      cv::imread(out + "/synth/walkable.png", cv::IMREAD_UNCHANGED);
  const cv::Mat obstacles =
      cv::imread(out + "/synth/map.png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(reference.type(), CV_8UC3);
  ASSERT_EQ(walkable.type(), CV_8UC1);
  ASSERT_EQ(obstacles.type(), CV_8UC1);
  EXPECT_EQ(reference.cols, 320);
  EXPECT_EQ(reference.rows, 240);
  EXPECT_EQ(cv::norm(reference, scene->reference, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(walkable, scene->walkable, cv::NORM_INF), 0);
  int walkable_pixels = 0;
  for (int r = 0; r < walkable.rows; ++r) {
    for (int c = 0; c < walkable.cols; ++c) {
      const uint8_t w = walkable.at<uint8_t>(r, c);
      ASSERT_TRUE(w == 0 || w == 1);
      EXPECT_EQ(obstacles.at<uint8_t>(r, c) != 0, w == 0) << r << "," << c;
      walkable_pixels += w;
    }
  }
  EXPECT_GT(walkable_pixels, walkable.total() / 2);
  EXPECT_LT(walkable_pixels, walkable.total() * 9 / 10);
}

TEST(SynthWriterTest, SameSeedGivesByteIdenticalFiles) {
  const std::string a = FreshDir("same_a"), b = FreshDir("same_b"),
                    c = FreshDir("other");
  ASSERT_TRUE(WriteScene(SmallOptions(11), a).ok());
  ASSERT_TRUE(WriteScene(SmallOptions(11), b).ok());
  ASSERT_TRUE(WriteScene(SmallOptions(12), c).ok());
  const auto files_a = ReadTree(a), files_b = ReadTree(b),
             files_c = ReadTree(c);
  ASSERT_EQ(files_a.size(), 6u);
  for (const auto& [path, content] : files_a) {
    ASSERT_TRUE(files_b.count(path)) << path;
    EXPECT_TRUE(files_b.at(path) == content)
        << path << " differs between two runs";
  }
  EXPECT_EQ(files_a.size(), files_b.size());
  EXPECT_NE(files_a.at("synth/obsmat.txt"), files_c.at("synth/obsmat.txt"));
}

TEST(SynthWriterTest, ScenesJsonKeepsOtherScenesAndReplacesItsOwn) {
  const std::string out = FreshDir("merge");
  Options first = SmallOptions();
  first.name = "first";
  Options second = SmallOptions(2);
  second.name = "second";
  ASSERT_TRUE(WriteScene(first, out).ok());
  ASSERT_TRUE(WriteScene(second, out).ok());
  ASSERT_TRUE(WriteScene(first, out).ok());
  const nlohmann::json doc = nlohmann::json::parse(Read(out + "/scenes.json"));
  ASSERT_EQ(doc["scenes"].size(), 2u);
  EXPECT_EQ(doc["scenes"][0]["name"], "second");
  EXPECT_EQ(doc["scenes"][1]["name"], "first");
  EXPECT_EQ(doc["scenes"][1]["annotations"], "first/obsmat.txt");
}

TEST(SynthWriterTest, RefusesToOverwriteAForeignScenesJson) {
  const std::string out = FreshDir("foreign");
  ASSERT_TRUE(WriteFileAtomically(out + "/scenes.json", "not json").ok());
  const absl::Status s = WriteScene(SmallOptions(), out);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
  EXPECT_EQ(Read(out + "/scenes.json"), "not json");
  EXPECT_FALSE(fs::exists(out + "/synth"));
}

}  // namespace
}  // namespace dcm::synth
