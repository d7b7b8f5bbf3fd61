// Hand-annotated label polygons: the JSON file format (see docs/labels.md),
// its reader and writer, and rasterisation.
//
// File format (pixel coordinates of the reference image; x = column,
// y = row, (0, 0) = centre of the top-left pixel; fractions allowed):
//   {"image_size": [w, h],
//    "walkable": {"positive": [[[x, y], [x, y], [x, y], ...], ...],
//                 "negative": [...], "unlabelled": [...]},
//    "obstacle": {...}}
// "walkable" and "obstacle" are optional, and so is each of their three
// lists. A polygon has at least 3 points. Unknown keys are errors.
#ifndef DCM_MAPS_POLYGONS_H_
#define DCM_MAPS_POLYGONS_H_

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry.h"

namespace dcm::maps {

using Polygon = std::vector<Point2>;

// The polygons of one label type.
struct PolygonLabels {
  std::vector<Polygon> positive = {};
  std::vector<Polygon> negative = {};
  // Regions to leave unlabelled whatever other sources say.
  std::vector<Polygon> unlabelled = {};

  friend bool operator==(const PolygonLabels& a, const PolygonLabels& b);
};

// The contents of one polygon annotation file.
struct PolygonAnnotation {
  // Size of the image the polygons were drawn on (width, height).
  cv::Size image_size;
  // Absent when the file has no section for the type.
  std::optional<PolygonLabels> walkable;
  std::optional<PolygonLabels> obstacle;

  friend bool operator==(const PolygonAnnotation& a,
                         const PolygonAnnotation& b);
};

// Returns the annotation in `json`. On error returns INVALID_ARGUMENT whose
// message starts with `source_name` and the JSON path of the bad element,
// e.g. "a.json: walkable.positive[2][1]: expected [x, y] ...".
absl::StatusOr<PolygonAnnotation> ParsePolygonAnnotation(
    const nlohmann::json& json, const std::string& source_name);

// Reads and parses the file at `path`. NOT_FOUND if it cannot be read,
// INVALID_ARGUMENT (naming the file) if it is not valid JSON or not a valid
// annotation.
absl::StatusOr<PolygonAnnotation> ReadPolygonFile(const std::string& path);

// Returns the JSON text of `annotation` (one polygon per line), which
// ReadPolygonFile reads back to an equal annotation.
std::string PolygonAnnotationToString(const PolygonAnnotation& annotation);

// Writes `annotation` to `path` atomically.
absl::Status WritePolygonFile(const std::string& path,
                              const PolygonAnnotation& annotation);

// Returns a CV_8UC1 image of `size`: 255 on pixels inside (or on the edge of)
// any of `polygons`, 0 elsewhere; the union of the polygons, clipped to the
// image. INVALID_ARGUMENT if size is empty.
absl::StatusOr<cv::Mat> RasterisePolygons(const std::vector<Polygon>& polygons,
                                          cv::Size size);

}  // namespace dcm::maps

#endif  // DCM_MAPS_POLYGONS_H_
