#include "store/manifest.h"

#include <gtest/gtest.h>

#include <string>

namespace dcm::store {
namespace {

Manifest Example() {
  Manifest m;
  m.kind = Kind::kMap;
  m.scene = "zara1";
  m.version = 12;
  m.created = absl::FromUnixSeconds(1797068820);  // 2026-12-12T09:47:00Z
  m.files = {{"map.pt", 1024, std::string(64, 'a')},
             {"render/labels.png", 7, std::string(64, 'b')}};
  m.metadata = {{"source_commit", "1c7097a"}, {"val", {{"ade", 0.5}}}};
  return m;
}

void ExpectInvalidField(const nlohmann::json& json, const std::string& field) {
  auto got = ManifestFromJson(json);
  ASSERT_FALSE(got.ok()) << json.dump();
  EXPECT_EQ(got.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(got.status().message().substr(0, field.size() + 1), field + ":")
      << got.status();
}

TEST(ManifestTest, RoundTripsThroughText) {
  const Manifest m = Example();
  auto text = SerializeManifest(m);
  ASSERT_TRUE(text.ok());
  EXPECT_NE(text->find("\"created\": \"2026-12-12T09:47:00Z\""),
            std::string::npos)
      << *text;
  auto back = ParseManifest(*text);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->format_version, 1);
  EXPECT_EQ(back->kind, Kind::kMap);
  EXPECT_EQ(back->scene, "zara1");
  EXPECT_EQ(back->version, 12);
  EXPECT_EQ(back->created, m.created);
  EXPECT_EQ(back->files, m.files);
  EXPECT_EQ(back->metadata, m.metadata);
}

TEST(ManifestTest, WeightsHaveNoSceneField) {
  Manifest m = Example();
  m.kind = Kind::kWeights;
  m.scene.clear();
  const nlohmann::json json = ManifestToJson(m);
  EXPECT_FALSE(json.contains("scene"));
  EXPECT_EQ(json["kind"], "weights");
  nlohmann::json bad = json;
  bad["scene"] = "eth";
  ExpectInvalidField(bad, "scene");
}

TEST(ManifestTest, ErrorsNameTheField) {
  const nlohmann::json good = ManifestToJson(Example());
  auto with = [&](auto edit) {
    nlohmann::json j = good;
    edit(j);
    return j;
  };
  ExpectInvalidField(with([](auto& j) { j.erase("version"); }), "version");
  ExpectInvalidField(with([](auto& j) { j["version"] = 0; }), "version");
  ExpectInvalidField(with([](auto& j) { j["version"] = "3"; }), "version");
  ExpectInvalidField(with([](auto& j) { j["kind"] = "model"; }), "kind");
  ExpectInvalidField(with([](auto& j) { j.erase("scene"); }), "scene");
  ExpectInvalidField(with([](auto& j) { j["scene"] = "../x"; }), "scene");
  ExpectInvalidField(with([](auto& j) { j["created"] = "2026-12-12"; }),
                     "created");
  ExpectInvalidField(
      with([](auto& j) { j["created"] = "2026-12-12T09:47:00+01:00"; }),
      "created");
  ExpectInvalidField(with([](auto& j) { j["files"] = "x"; }), "files");
  ExpectInvalidField(with([](auto& j) { j["files"][1]["size"] = -1; }),
                     "files[1].size");
  ExpectInvalidField(with([](auto& j) { j["files"][0]["sha256"] = "ABC"; }),
                     "files[0].sha256");
  ExpectInvalidField(with([](auto& j) { j["files"][0].erase("path"); }),
                     "files[0].path");
  ExpectInvalidField(with([](auto& j) { j["files"][0]["path"] = "/etc/x"; }),
                     "files[0].path");
  ExpectInvalidField(with([](auto& j) { j["files"][0]["path"] = "a/../b"; }),
                     "files[0].path");
  ExpectInvalidField(
      with([](auto& j) { j["files"][0]["path"] = "manifest.json"; }),
      "files[0].path");
  ExpectInvalidField(
      with([](auto& j) { j["files"][1]["path"] = j["files"][0]["path"]; }),
      "files[1].path");
  ExpectInvalidField(with([](auto& j) { j["metadata"] = 3; }), "metadata");
  ExpectInvalidField(nlohmann::json::array(), "manifest");
}

TEST(ManifestTest, NewerFormatIsFailedPrecondition) {
  nlohmann::json json = ManifestToJson(Example());
  json["format_version"] = 2;
  EXPECT_EQ(ManifestFromJson(json).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST(ManifestTest, UnknownFieldsAreIgnored) {
  nlohmann::json json = ManifestToJson(Example());
  json["future_field"] = true;
  EXPECT_TRUE(ManifestFromJson(json).ok());
}

TEST(ManifestTest, NotJsonIsInvalidArgument) {
  auto got = ParseManifest("{\"format_version\": 1,");
  EXPECT_EQ(got.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(got.status().message().find("not valid JSON"), std::string::npos);
}

// Found by fuzz/manifest_fuzzer.cc: a number beyond double made the JSON
// parser throw out_of_range, which ParseManifest did not catch, so any
// process scanning the store terminated.
TEST(ManifestTest, NumberBeyondDoubleIsInvalidArgument) {
  for (const char* text :
       {R"({"files": 41e4649, "version": 1})",
        R"({"format_version": 1, "kind": "weights", "version": 1e400, "files": []})",
        R"({"files": [{"path": "a", "size": -1e999, "sha256": "x"}]})"}) {
    const auto m = ParseManifest(text);
    EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument) << text;
    EXPECT_NE(m.status().message().find("not valid JSON"), std::string::npos)
        << m.status();
  }
}

TEST(ManifestTest, NonUtf8MetadataCannotBeSerialized) {
  Manifest m = Example();
  m.metadata["note"] = std::string("\xff\xfe");
  EXPECT_EQ(SerializeManifest(m).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ManifestTest, SceneNames) {
  for (const char* ok : {"eth", "zara1", "students_3", "a.b-c", "0"}) {
    EXPECT_TRUE(IsValidSceneName(ok)) << ok;
  }
  for (const char* bad :
       {"", ".", "..", ".hidden", "a/b", "-x", "_x", "a b", "é"}) {
    EXPECT_FALSE(IsValidSceneName(bad)) << bad;
  }
  EXPECT_FALSE(IsValidSceneName(std::string(65, 'a')));
}

TEST(ManifestTest, KindNames) {
  EXPECT_EQ(KindName(Kind::kWeights), "weights");
  EXPECT_EQ(KindName(Kind::kMap), "map");
  EXPECT_EQ(*ParseKind("map"), Kind::kMap);
  EXPECT_FALSE(ParseKind("maps").ok());
}

}  // namespace
}  // namespace dcm::store
