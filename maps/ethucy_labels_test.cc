// Builds the label layers of the five real ETH/UCY scenes from the label JSON
// documented in docs/labels.md (read from that file, so the documentation is
// what is tested) and checks trainer/scenes/ethucy.json carries the same. Skips
// when the data are absent. With DCM_MAPS_RENDER_DIR set, also writes
// <scene>_<type>.png renders there.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "common/file.h"
#include "maps/labels.h"
#include "maps/render.h"
#include "tests/testing/paths.h"

namespace dcm::maps {
namespace {

using nlohmann::json;

// Returns the JSON of the first ```json block after the line "### <scene>".
absl::StatusOr<json> SceneJsonFromDoc(const std::string& doc,
                                      const std::string& scene) {
  std::istringstream in(doc);
  std::string line;
  bool in_section = false;
  bool in_block = false;
  std::string block;
  while (std::getline(in, line)) {
    if (!in_section) {
      in_section = line == "### " + scene;
    } else if (!in_block) {
      in_block = line == "```json";
    } else if (line == "```") {
      json parsed = json::parse(block, nullptr, /*allow_exceptions=*/false);
      if (parsed.is_discarded())
        return absl::InvalidArgumentError("bad JSON for " + scene);
      return parsed;
    } else {
      block += line + "\n";
    }
  }
  return absl::NotFoundError("no ```json block under ### " + scene);
}

class EthUcyLabelsTest : public ::testing::TestWithParam<std::string> {};

TEST_P(EthUcyLabelsTest, DocumentedLabelsAreSane) {
  const std::string root = testing::EthUcyRoot();
  const std::string scene = GetParam();
  if (!std::filesystem::is_directory(std::filesystem::path(root) / scene)) {
    GTEST_SKIP() << "ETH/UCY data not found at " << root << "/" << scene
                 << " (set DCM_ETHUCY_ROOT)";
  }
  const std::string doc_path = testing::SourceDir() + "/docs/labels.md";
  absl::StatusOr<std::string> doc = ReadFileToString(doc_path);
  ASSERT_TRUE(doc.ok()) << doc.status();
  absl::StatusOr<json> scene_json = SceneJsonFromDoc(*doc, scene);
  ASSERT_TRUE(scene_json.ok()) << scene_json.status();
  ASSERT_TRUE(scene_json->contains("labels")) << scene;
  // The scene description the trainer uses must carry exactly this block.
  const std::string scenes_path =
      testing::SourceDir() + "/trainer/scenes/ethucy.json";
  absl::StatusOr<std::string> scenes_text = ReadFileToString(scenes_path);
  ASSERT_TRUE(scenes_text.ok()) << scenes_text.status();
  const json scenes = json::parse(*scenes_text);
  bool found = false;
  for (const json& s : scenes["scenes"]) {
    if (s["name"] != scene) continue;
    found = true;
    EXPECT_EQ(s["labels"], (*scene_json)["labels"])
        << "trainer/scenes/ethucy.json and docs/labels.md disagree for "
        << scene;
  }
  EXPECT_TRUE(found) << scene << " missing from " << scenes_path;
  absl::StatusOr<LabelSpec> spec = ParseLabelSpec((*scene_json)["labels"]);
  ASSERT_TRUE(spec.ok()) << spec.status();

  const cv::Mat reference =
      cv::imread(root + "/" + scene + "/reference.png", cv::IMREAD_COLOR);
  ASSERT_FALSE(reference.empty());
  const LabelOptions defaults;
  absl::StatusOr<LabelLayers> layers =
      BuildLabels(*spec, root, reference.size(), defaults);
  ASSERT_TRUE(layers.ok()) << layers.status();
  absl::StatusOr<LabelLayers> full =
      BuildLabels(*spec, root, reference.size(), {.coverage = 1.0});
  ASSERT_TRUE(full.ok()) << full.status();

  const double area = reference.total();
  const double kept = cv::countNonZero(layers->kept_tiles) / area;
  EXPECT_GT(kept, defaults.coverage - 0.1);
  EXPECT_LT(kept, defaults.coverage + 0.1);
  const std::string render_dir = testing::EnvOr("DCM_MAPS_RENDER_DIR", "");
  for (LabelType type : kLabelTypes) {
    const std::string name(LabelTypeName(type));
    const LayerStats stats = ComputeLayerStats(layers->layer(type));
    const LayerStats all = ComputeLayerStats(full->layer(type));
    std::cout << scene << " " << name << ": " << FormatLayerStats(stats)
              << " | coverage 1: " << FormatLayerStats(all) << "\n";
    EXPECT_GT(stats.positive, 100) << name;
    EXPECT_GT(stats.negative, 100) << name;
    EXPECT_LE(stats.labelled_fraction(), kept) << name;
    EXPECT_GT(all.labelled_fraction(), 0.2) << name;
    EXPECT_LT(all.labelled_fraction(), 0.99) << name;  // Margins leave bands.
    if (!render_dir.empty()) {
      for (const auto& [suffix, set] :
           {std::pair{"", &*layers}, std::pair{"_full", &*full}}) {
        absl::StatusOr<cv::Mat> picture =
            RenderLabelLayer(reference, set->layer(type));
        ASSERT_TRUE(picture.ok()) << picture.status();
        ASSERT_TRUE(
            WritePng(render_dir + "/" + scene + "_" + name + suffix + ".png",
                     *picture)
                .ok());
      }
    }
  }
  // No pixel may be both walkable and an obstacle.
  EXPECT_EQ(cv::countNonZero((full->walkable == 1) & (full->obstacle == 1)), 0);
}

INSTANTIATE_TEST_SUITE_P(Scenes, EthUcyLabelsTest,
                         ::testing::Values("eth", "hotel", "zara1", "zara2",
                                           "students3"));

}  // namespace
}  // namespace dcm::maps
