#include "maps/polygons.h"

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/file.h"
#include "common/status.h"
#include "maps/cv_call.h"

namespace dcm::maps {
namespace {

using nlohmann::json;

// Coordinates are rasterised in 1/256 pixel fixed point.
constexpr int kShift = 8;
constexpr double kMaxCoordinate = 1e6;

class Parser {
 public:
  explicit Parser(const std::string& source) : source_(source) {}

  absl::Status Error(const std::string& path, absl::string_view what) const {
    return absl::InvalidArgumentError(
        absl::StrCat(source_, ": ", path, ": ", what));
  }

  absl::StatusOr<Point2> ParsePoint(const json& j,
                                    const std::string& path) const {
    if (!j.is_array() || j.size() != 2 || !j[0].is_number() ||
        !j[1].is_number()) {
      return Error(
          path, absl::StrCat("expected [x, y] with 2 numbers, got ", j.dump()));
    }
    const Point2 p{j[0].get<double>(), j[1].get<double>()};
    if (!IsFinite(p) || std::abs(p.x) > kMaxCoordinate ||
        std::abs(p.y) > kMaxCoordinate) {
      return Error(path,
                   absl::StrCat("coordinates must be finite and within +-",
                                kMaxCoordinate, ", got ", j.dump()));
    }
    return p;
  }

  absl::StatusOr<std::vector<Polygon>> ParseList(
      const json& j, const std::string& path) const {
    if (!j.is_array()) return Error(path, "expected a list of polygons");
    std::vector<Polygon> polygons;
    for (size_t i = 0; i < j.size(); ++i) {
      const std::string poly_path = absl::StrCat(path, "[", i, "]");
      if (!j[i].is_array())
        return Error(poly_path, "expected a polygon: a list of [x, y]");
      if (j[i].size() < 3) {
        return Error(poly_path,
                     absl::StrCat("a polygon needs at least 3 points, got ",
                                  j[i].size()));
      }
      Polygon polygon;
      for (size_t k = 0; k < j[i].size(); ++k) {
        ASSIGN_OR_RETURN(
            Point2 p,
            ParsePoint(j[i][k], absl::StrCat(poly_path, "[", k, "]")));
        polygon.push_back(p);
      }
      polygons.push_back(std::move(polygon));
    }
    return polygons;
  }

  absl::StatusOr<PolygonLabels> ParseSection(const json& j,
                                             const std::string& path) const {
    if (!j.is_object()) return Error(path, "expected an object");
    PolygonLabels labels;
    for (const auto& [key, value] : j.items()) {
      const std::string child = absl::StrCat(path, ".", key);
      if (key == "positive") {
        ASSIGN_OR_RETURN(labels.positive, ParseList(value, child));
      } else if (key == "negative") {
        ASSIGN_OR_RETURN(labels.negative, ParseList(value, child));
      } else if (key == "unlabelled") {
        ASSIGN_OR_RETURN(labels.unlabelled, ParseList(value, child));
      } else {
        return Error(child,
                     "unknown key (expected positive, negative, unlabelled)");
      }
    }
    return labels;
  }

  absl::StatusOr<PolygonAnnotation> Parse(const json& j) const {
    if (!j.is_object()) return Error("(root)", "expected an object");
    PolygonAnnotation out;
    bool have_size = false;
    for (const auto& [key, value] : j.items()) {
      if (key == "image_size") {
        if (!value.is_array() || value.size() != 2 ||
            !value[0].is_number_integer() || !value[1].is_number_integer() ||
            value[0].get<int64_t>() < 1 || value[1].get<int64_t>() < 1 ||
            value[0].get<int64_t>() > 1 << 16 ||
            value[1].get<int64_t>() > 1 << 16) {
          return Error(
              key,
              absl::StrCat("expected [width, height] positive integers, got ",
                           value.dump()));
        }
        out.image_size = cv::Size(value[0].get<int>(), value[1].get<int>());
        have_size = true;
      } else if (key == "walkable") {
        ASSIGN_OR_RETURN(out.walkable, ParseSection(value, key));
      } else if (key == "obstacle") {
        ASSIGN_OR_RETURN(out.obstacle, ParseSection(value, key));
      } else {
        return Error(key,
                     "unknown key (expected image_size, walkable, obstacle)");
      }
    }
    if (!have_size) return Error("image_size", "missing");
    return out;
  }

 private:
  const std::string source_;
};

void AppendList(absl::string_view key, const std::vector<Polygon>& list,
                bool last, std::string* out) {
  absl::StrAppend(out, "    \"", key, "\": [");
  for (size_t i = 0; i < list.size(); ++i) {
    json polygon = json::array();
    for (const Point2& p : list[i]) polygon.push_back({p.x, p.y});
    absl::StrAppend(out, i == 0 ? "\n      " : ",\n      ", polygon.dump());
  }
  absl::StrAppend(out, list.empty() ? "]" : "\n    ]", last ? "\n" : ",\n");
}

void AppendSection(absl::string_view key, const PolygonLabels& labels,
                   std::string* out) {
  absl::StrAppend(out, ",\n  \"", key, "\": {\n");
  AppendList("positive", labels.positive, false, out);
  AppendList("negative", labels.negative, false, out);
  AppendList("unlabelled", labels.unlabelled, true, out);
  absl::StrAppend(out, "  }");
}

}  // namespace

bool operator==(const PolygonLabels& a, const PolygonLabels& b) {
  return a.positive == b.positive && a.negative == b.negative &&
         a.unlabelled == b.unlabelled;
}

bool operator==(const PolygonAnnotation& a, const PolygonAnnotation& b) {
  return a.image_size == b.image_size && a.walkable == b.walkable &&
         a.obstacle == b.obstacle;
}

absl::StatusOr<PolygonAnnotation> ParsePolygonAnnotation(
    const json& json_value, const std::string& source_name) {
  return Parser(source_name).Parse(json_value);
}

absl::StatusOr<PolygonAnnotation> ReadPolygonFile(const std::string& path) {
  ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  json parsed;
  try {
    parsed = json::parse(text);
  } catch (const json::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": invalid JSON: ", e.what()));
  }
  return ParsePolygonAnnotation(parsed, path);
}

std::string PolygonAnnotationToString(const PolygonAnnotation& annotation) {
  std::string out =
      absl::StrCat("{\n  \"image_size\": [", annotation.image_size.width, ", ",
                   annotation.image_size.height, "]");
  if (annotation.walkable)
    AppendSection("walkable", *annotation.walkable, &out);
  if (annotation.obstacle)
    AppendSection("obstacle", *annotation.obstacle, &out);
  absl::StrAppend(&out, "\n}\n");
  return out;
}

absl::Status WritePolygonFile(const std::string& path,
                              const PolygonAnnotation& annotation) {
  return WriteFileAtomically(path, PolygonAnnotationToString(annotation));
}

absl::StatusOr<cv::Mat> RasterisePolygons(const std::vector<Polygon>& polygons,
                                          cv::Size size) {
  if (size.width < 1 || size.height < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "RasterisePolygons: empty size ", size.width, "x", size.height));
  }
  return internal::CvCall(
      "RasterisePolygons", [&]() -> absl::StatusOr<cv::Mat> {
        cv::Mat out(size, CV_8UC1, cv::Scalar(0));
        for (const Polygon& polygon : polygons) {
          std::vector<cv::Point> points;
          for (const Point2& p : polygon) {
            points.emplace_back(
                static_cast<int>(std::lround(p.x * (1 << kShift))),
                static_cast<int>(std::lround(p.y * (1 << kShift))));
          }
          // One call per polygon so that overlaps add up (union), not cancel.
          const cv::Point* contour = points.data();
          const int count = static_cast<int>(points.size());
          cv::fillPoly(out, &contour, &count, 1, cv::Scalar(255), cv::LINE_8,
                       kShift);
        }
        return out;
      });
}

}  // namespace dcm::maps
