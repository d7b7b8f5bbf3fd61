#include "trainer/scene_spec.h"

#include <filesystem>
#include <set>

#include "absl/strings/str_cat.h"
#include "common/file.h"
#include "common/status.h"

namespace dcm::trainer {
namespace {

using nlohmann::json;

absl::Status FieldError(const std::string& where, const std::string& field,
                        const std::string& what) {
  return absl::InvalidArgumentError(
      absl::StrCat(where, ": field '", field, "': ", what));
}

absl::StatusOr<std::string> RequiredString(const json& j,
                                           const std::string& where,
                                           const std::string& field) {
  if (!j.contains(field)) return FieldError(where, field, "missing");
  if (!j[field].is_string() || j[field].get<std::string>().empty()) {
    return FieldError(where, field, "must be a non-empty string");
  }
  return j[field].get<std::string>();
}

absl::StatusOr<HomographySpec> ParseHomography(const json& j,
                                               const std::string& where) {
  if (!j.is_object())
    return FieldError(where, "homography", "must be an object");
  HomographySpec spec;
  const std::string order = j.value("pixel_order", std::string("col_row"));
  if (order == "row_col") {
    spec.pixel_order = PixelOrder::kRowCol;
  } else if (order != "col_row") {
    return FieldError(where, "homography.pixel_order",
                      "must be \"row_col\" or \"col_row\"");
  }
  const bool has_file = j.contains("file");
  const bool has_matrix = j.contains("world_from_pixel");
  if (has_file == has_matrix) {
    return FieldError(where, "homography",
                      "needs exactly one of 'file' or 'world_from_pixel'");
  }
  if (has_file) {
    if (!j["file"].is_string())
      return FieldError(where, "homography.file", "must be a string");
    spec.file = j["file"].get<std::string>();
    return spec;
  }
  const json& m = j["world_from_pixel"];
  Eigen::Matrix3d matrix;
  if (!m.is_array() || m.size() != 3) {
    return FieldError(where, "homography.world_from_pixel",
                      "must be a 3x3 array of numbers");
  }
  for (int r = 0; r < 3; ++r) {
    if (!m[r].is_array() || m[r].size() != 3) {
      return FieldError(where, "homography.world_from_pixel",
                        "must be a 3x3 array of numbers");
    }
    for (int c = 0; c < 3; ++c) {
      if (!m[r][c].is_number()) {
        return FieldError(where, "homography.world_from_pixel",
                          "must be a 3x3 array of numbers");
      }
      matrix(r, c) = m[r][c].get<double>();
    }
  }
  spec.matrix = matrix;
  return spec;
}

absl::StatusOr<SceneSpec> ParseScene(const json& j, const std::string& where) {
  if (!j.is_object())
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": must be an object"));
  SceneSpec spec;
  ASSIGN_OR_RETURN(spec.name, RequiredString(j, where, "name"));
  const std::string scene_where =
      absl::StrCat(where, " (scene '", spec.name, "')");
  ASSIGN_OR_RETURN(const std::string format,
                   RequiredString(j, scene_where, "format"));
  if (format == "ewap") {
    spec.format = AnnotationFormat::kEwap;
  } else if (format == "vsp") {
    spec.format = AnnotationFormat::kVsp;
  } else if (format == "sgan") {
    spec.format = AnnotationFormat::kSgan;
  } else {
    return FieldError(scene_where, "format",
                      "must be one of ewap, vsp, sgan; got '" + format + "'");
  }
  ASSIGN_OR_RETURN(spec.annotations,
                   RequiredString(j, scene_where, "annotations"));
  ASSIGN_OR_RETURN(spec.reference_image,
                   RequiredString(j, scene_where, "reference_image"));
  if (!j.contains("homography"))
    return FieldError(scene_where, "homography", "missing");
  ASSIGN_OR_RETURN(spec.homography,
                   ParseHomography(j["homography"], scene_where));
  if (!j.contains("frame_step") || !j["frame_step"].is_number_integer() ||
      j["frame_step"].get<int>() <= 0) {
    return FieldError(scene_where, "frame_step", "must be a positive integer");
  }
  spec.frame_step = j["frame_step"].get<int>();
  if (j.contains("seconds_per_step")) {
    if (!j["seconds_per_step"].is_number() ||
        j["seconds_per_step"].get<double>() <= 0) {
      return FieldError(scene_where, "seconds_per_step",
                        "must be a positive number");
    }
    spec.seconds_per_step = j["seconds_per_step"].get<double>();
  }
  if (spec.format == AnnotationFormat::kVsp) {
    if (!j.contains("vsp_origin") || !j["vsp_origin"].is_array() ||
        j["vsp_origin"].size() != 2 || !j["vsp_origin"][0].is_number() ||
        !j["vsp_origin"][1].is_number()) {
      return FieldError(scene_where, "vsp_origin",
                        "vsp scenes need [column, row] of the origin");
    }
    spec.vsp_origin = {j["vsp_origin"][0].get<double>(),
                       j["vsp_origin"][1].get<double>()};
  }
  if (j.contains("labels")) {
    if (!j["labels"].is_object())
      return FieldError(scene_where, "labels", "must be an object");
    spec.labels = j["labels"];
  } else {
    spec.labels = json::object();
  }
  return spec;
}

}  // namespace

const char* AnnotationFormatName(AnnotationFormat format) {
  switch (format) {
    case AnnotationFormat::kEwap:
      return "ewap";
    case AnnotationFormat::kVsp:
      return "vsp";
    case AnnotationFormat::kSgan:
      return "sgan";
  }
  return "?";
}

absl::StatusOr<std::vector<SceneSpec>> ParseSceneFile(
    const std::string& text, const std::string& source) {
  json root = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": not valid JSON"));
  }
  if (!root.is_object() || !root.contains("scenes") ||
      !root["scenes"].is_array()) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": expected {\"scenes\": [...]}"));
  }
  std::vector<SceneSpec> scenes;
  std::set<std::string> names;
  for (size_t i = 0; i < root["scenes"].size(); ++i) {
    ASSIGN_OR_RETURN(SceneSpec spec,
                     ParseScene(root["scenes"][i],
                                absl::StrCat(source, ": scenes[", i, "]")));
    if (!names.insert(spec.name).second) {
      return absl::InvalidArgumentError(absl::StrCat(
          source, ": scenes[", i, "]: duplicate scene name '", spec.name, "'"));
    }
    scenes.push_back(std::move(spec));
  }
  if (scenes.empty())
    return absl::InvalidArgumentError(absl::StrCat(source, ": no scenes"));
  return scenes;
}

absl::StatusOr<std::vector<SceneSpec>> ReadSceneFile(const std::string& path) {
  ASSIGN_OR_RETURN(const std::string text, ReadFileToString(path));
  return ParseSceneFile(text, path);
}

std::string Resolve(const std::string& data_root, const std::string& relative) {
  return (std::filesystem::path(data_root) / relative).string();
}

}  // namespace dcm::trainer
