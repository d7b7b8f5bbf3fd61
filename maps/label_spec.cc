// The JSON side of maps/labels.h: ParseLabelSpec and LabelSpecToJson.
#include <algorithm>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/status.h"
#include "maps/labels.h"

namespace dcm::maps {
namespace {

using nlohmann::json;

constexpr int kMaxMaskValue = 65535;
constexpr char kNonzero[] = "nonzero";

absl::Status Error(const std::string& path, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(path, ": ", what));
}

absl::StatusOr<ValueSet> ParseValueSet(const json& j, const std::string& path) {
  ValueSet set;
  if (j.is_string() && j.get<std::string>() == kNonzero) {
    set.nonzero = true;
    return set;
  }
  if (!j.is_array()) {
    return Error(
        path,
        absl::StrCat("expected a list of pixel values or \"nonzero\", got ",
                     j.dump()));
  }
  for (size_t i = 0; i < j.size(); ++i) {
    if (!j[i].is_number_integer() || j[i].get<int64_t>() < 0 ||
        j[i].get<int64_t>() > kMaxMaskValue) {
      return Error(absl::StrCat(path, "[", i, "]"),
                   absl::StrCat("expected an integer pixel value in [0, ",
                                kMaxMaskValue, "], got ", j[i].dump()));
    }
    set.values.push_back(j[i].get<int>());
  }
  return set;
}

absl::StatusOr<LabelSource> ParseSource(const json& j,
                                        const std::string& path) {
  if (!j.is_object()) return Error(path, "expected an object");
  const bool is_mask = j.contains("mask");
  const bool is_polygons = j.contains("polygons");
  if (is_mask == is_polygons) {
    return Error(path,
                 "a source needs exactly one of \"mask\" and \"polygons\"");
  }
  LabelSource source;
  source.kind =
      is_mask ? LabelSource::Kind::kMask : LabelSource::Kind::kPolygons;
  for (const auto& [key, value] : j.items()) {
    const std::string child = absl::StrCat(path, ".", key);
    if (key == "mask" || key == "polygons") {
      if (!value.is_string() || value.get<std::string>().empty()) {
        return Error(child, "expected a non-empty path string");
      }
      source.path = value.get<std::string>();
    } else if (key == "margin_px") {
      if (!value.is_number_integer() || value.get<int64_t>() < 0 ||
          value.get<int64_t>() > 1000) {
        return Error(child,
                     absl::StrCat("expected an integer in [0, 1000], got ",
                                  value.dump()));
      }
      source.margin_px = value.get<int>();
    } else if (key == "enclosed") {
      if (!value.is_boolean()) return Error(child, "expected true or false");
      source.enclosed = value.get<bool>();
    } else if (is_mask && key == "positive") {
      ASSIGN_OR_RETURN(source.positive, ParseValueSet(value, child));
    } else if (is_mask && key == "negative") {
      ASSIGN_OR_RETURN(source.negative, ParseValueSet(value, child));
    } else if (is_mask && key == "unlabelled") {
      ASSIGN_OR_RETURN(source.unlabelled, ParseValueSet(value, child));
    } else {
      return Error(child,
                   is_mask ? "unknown key (expected mask, positive, negative, "
                             "unlabelled, margin_px, enclosed)"
                           : "unknown key (expected polygons, margin_px, "
                             "enclosed; a polygon "
                             "file carries its own regions)");
    }
  }
  if (is_mask && !j.contains("positive") && !j.contains("negative") &&
      !j.contains("unlabelled")) {
    return Error(
        path,
        "a mask source needs \"positive\", \"negative\" or \"unlabelled\"");
  }
  return source;
}

json ValueSetToJson(const ValueSet& set) {
  if (set.nonzero) return kNonzero;
  return set.values;
}

}  // namespace

bool ValueSet::Contains(int value) const {
  if (nonzero) return value != 0;
  return std::find(values.begin(), values.end(), value) != values.end();
}

absl::StatusOr<LabelSpec> ParseLabelSpec(const json& labels) {
  if (!labels.is_object()) return Error("labels", "expected an object");
  LabelSpec spec;
  for (const auto& [key, value] : labels.items()) {
    const std::string path = absl::StrCat("labels.", key);
    std::vector<LabelSource>* out = nullptr;
    if (key == LabelTypeName(LabelType::kWalkable)) {
      out = &spec.walkable;
    } else if (key == LabelTypeName(LabelType::kObstacle)) {
      out = &spec.obstacle;
    } else {
      return Error(path, "unknown label type (expected walkable, obstacle)");
    }
    if (!value.is_array()) return Error(path, "expected a list of sources");
    for (size_t i = 0; i < value.size(); ++i) {
      ASSIGN_OR_RETURN(LabelSource source,
                       ParseSource(value[i], absl::StrCat(path, "[", i, "]")));
      out->push_back(std::move(source));
    }
  }
  return spec;
}

json LabelSpecToJson(const LabelSpec& spec) {
  json out = json::object();
  for (LabelType type : kLabelTypes) {
    json list = json::array();
    for (const LabelSource& s : spec.sources(type)) {
      json j = json::object();
      if (s.kind == LabelSource::Kind::kPolygons) {
        j["polygons"] = s.path;
      } else {
        j["mask"] = s.path;
        if (!s.positive.empty()) j["positive"] = ValueSetToJson(s.positive);
        if (!s.negative.empty()) j["negative"] = ValueSetToJson(s.negative);
        if (!s.unlabelled.empty())
          j["unlabelled"] = ValueSetToJson(s.unlabelled);
        if (j.size() == 1) j["positive"] = json::array();  // Keep it parseable.
      }
      if (s.margin_px) j["margin_px"] = *s.margin_px;
      if (s.enclosed) j["enclosed"] = true;
      list.push_back(std::move(j));
    }
    out[std::string(LabelTypeName(type))] = std::move(list);
  }
  return out;
}

}  // namespace dcm::maps
