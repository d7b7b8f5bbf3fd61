#include "trainer/scene_spec.h"

#include <gtest/gtest.h>

namespace dcm::trainer {
namespace {

TEST(SceneSpecTest, BuiltinDescriptionListsTheFivePaperScenes) {
  auto scenes = ParseSceneFile(BuiltinEthUcyScenes(), "ethucy.json");
  ASSERT_TRUE(scenes.ok()) << scenes.status();
  ASSERT_EQ(scenes->size(), 5u);
  EXPECT_EQ((*scenes)[0].name, "eth");
  EXPECT_EQ((*scenes)[0].format, AnnotationFormat::kEwap);
  EXPECT_EQ((*scenes)[0].frame_step, 6);
  EXPECT_EQ((*scenes)[0].homography.pixel_order, PixelOrder::kRowCol);
  EXPECT_EQ((*scenes)[4].name, "students3");
  EXPECT_EQ((*scenes)[4].format, AnnotationFormat::kVsp);
  EXPECT_DOUBLE_EQ((*scenes)[4].vsp_origin[0], 360.0);
  ASSERT_TRUE((*scenes)[4].homography.matrix.has_value());
  EXPECT_DOUBLE_EQ((*(*scenes)[4].homography.matrix)(1, 2), 13.74680446);
  EXPECT_TRUE((*scenes)[2].labels.contains("walkable"));
}

TEST(SceneSpecTest, ErrorsNameTheSceneAndField) {
  const std::string text =
      R"({"scenes": [{"name": "x", "format": "ewap", "annotations": "a",
      "reference_image": "r.png", "homography": {"file": "H.txt"}, "frame_step": 0}]})";
  auto scenes = ParseSceneFile(text, "f.json");
  ASSERT_FALSE(scenes.ok());
  EXPECT_NE(scenes.status().message().find("scene 'x'"), std::string::npos)
      << scenes.status();
  EXPECT_NE(scenes.status().message().find("'frame_step'"), std::string::npos);
}

TEST(SceneSpecTest, RefusesUnknownFormatMissingFieldsAndDuplicates) {
  auto bad_format = ParseSceneFile(
      R"({"scenes": [{"name": "x", "format": "csv", "annotations": "a", "reference_image": "r",
          "homography": {"file": "H"}, "frame_step": 10}]})",
      "f.json");
  EXPECT_NE(bad_format.status().message().find("'format'"), std::string::npos);
  auto missing = ParseSceneFile(
      R"({"scenes": [{"name": "x", "format": "ewap"}]})", "f.json");
  EXPECT_NE(missing.status().message().find("'annotations': missing"),
            std::string::npos);
  auto vsp_origin = ParseSceneFile(
      R"({"scenes": [{"name": "x", "format": "vsp", "annotations": "a", "reference_image": "r",
          "homography": {"file": "H"}, "frame_step": 10}]})",
      "f.json");
  EXPECT_NE(vsp_origin.status().message().find("'vsp_origin'"),
            std::string::npos);
  const std::string one =
      R"({"name": "x", "format": "ewap", "annotations": "a", "reference_image": "r",
          "homography": {"file": "H"}, "frame_step": 10})";
  auto dup =
      ParseSceneFile("{\"scenes\": [" + one + "," + one + "]}", "f.json");
  EXPECT_NE(dup.status().message().find("duplicate scene name 'x'"),
            std::string::npos);
  EXPECT_FALSE(ParseSceneFile("{not json", "f.json").ok());
  auto both = ParseSceneFile(
      R"({"scenes": [{"name": "x", "format": "ewap", "annotations": "a", "reference_image": "r",
          "homography": {"file": "H", "world_from_pixel": [[1,0,0],[0,1,0],[0,0,1]]},
          "frame_step": 10}]})",
      "f.json");
  EXPECT_NE(both.status().message().find("exactly one of"), std::string::npos);
}

}  // namespace
}  // namespace dcm::trainer
