// Semantic label layers L_{l,i} (paper, "Semantic Label Reconstruction"):
// for each type i in {walkable, obstacle} a CV_8SC1 image of the reference
// image's size holding 1 (positive), -1 (negative) or 0 (no label).
//
// Layers are built from label sources listed in a scene description:
//   "labels": {"walkable": [<source>, ...], "obstacle": [<source>, ...]}
// where a source is a mask image with the pixel values that count as
//   {"mask": "eth/walkable.png", "positive": [1], "negative": [0]}
// (a list of values or "nonzero"; also optional "unlabelled": values that
// veto any label, "margin_px": a per-source margin, and "enclosed": true to
// keep only regions that do not touch the image edge), or a polygon file
//   {"polygons": "myscene/labels.json"}            (see maps/polygons.h).
//
// The rule (docs/labels.md gives the reasons):
//  1. Each source has a boundary band: the pixels within its margin (a disc
//     of radius margin_px) of a boundary between its regions (positive,
//     negative, unlabelled, neither). The band joins its unlabelled region.
//     The image edge is not a boundary.
//  2. A pixel is 1 if some source calls it positive and none negative, -1 if
//     the reverse; 0 if no source labels it, if sources disagree, or if it is
//     in any source's unlabelled region (bands included).
//  3. Only pixels inside a seeded random subset of square tiles, a fraction
//     `coverage` of all tiles, keep their labels.
#ifndef DCM_MAPS_LABELS_H_
#define DCM_MAPS_LABELS_H_

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace dcm::maps {

enum class LabelType { kWalkable = 0, kObstacle = 1 };
inline constexpr std::array<LabelType, 2> kLabelTypes = {LabelType::kWalkable,
                                                         LabelType::kObstacle};

// Returns "walkable" or "obstacle" (the JSON keys).
const char* LabelTypeName(LabelType type);

// A set of mask pixel values: a list, or every non-zero value.
struct ValueSet {
  bool nonzero = false;
  std::vector<int> values;  // Used when !nonzero.

  bool Contains(int value) const;
  bool empty() const { return !nonzero && values.empty(); }
};

// One label source of one type.
struct LabelSource {
  enum class Kind { kMask, kPolygons };
  Kind kind = Kind::kMask;
  // Path of the mask image or polygon file, relative to the data root.
  std::string path;
  // Mask pixel values of each region (kMask only; polygon files carry their
  // own regions).
  ValueSet positive;
  ValueSet negative;
  ValueSet unlabelled;
  // Overrides LabelOptions::margin_px for this source when set.
  std::optional<int> margin_px;
  // Keeps only the parts of each region that do not touch the image edge
  // (8-connected components), e.g. the holes of a walkable mask: benches,
  // tree grates. JSON "enclosed": true.
  bool enclosed = false;
};

// The label sources of a scene.
struct LabelSpec {
  std::vector<LabelSource> walkable;
  std::vector<LabelSource> obstacle;

  const std::vector<LabelSource>& sources(LabelType type) const;
};

struct LabelOptions {
  // Erosion of each source's regions, in pixels. Default: 3.
  int margin_px = 3;
  // Fraction of tiles that keep their labels, in [0, 1]; 1 keeps all.
  // Default: 0.5.
  double coverage = 0.5;
  // Tile side in pixels (edge tiles may be smaller). Default: 64.
  int tile_px = 64;
  // Seed of the tile choice; the same seed and image size give the same
  // tiles. Default: 1.
  uint64_t seed = 1;
};

// The label layers of one scene; every Mat has the reference image's size.
struct LabelLayers {
  cv::Mat walkable;    // CV_8SC1, values in {1, -1, 0}.
  cv::Mat obstacle;    // CV_8SC1, values in {1, -1, 0}.
  cv::Mat kept_tiles;  // CV_8UC1, 255 inside the tiles kept by `coverage`.

  const cv::Mat& layer(LabelType type) const;
};

// Where the label layers say people do not walk, as the penalty image of
// training's off-walkable loss (predictor::OffWalkableLoss): the pixels
// labelled not walkable (walkable < 0 or obstacle > 0) blurred with a
// Gaussian of `sigma_px` (a point near them gets a gradient away from
// them), plus their depth (distance to the nearest other pixel) divided by
// 4 x sigma_px (a point deep inside a labelled obstacle is still pushed
// out). Unlabelled pixels count as walkable. The layers are CV_32FC1 or
// CV_8SC1 of one size; returns CV_32FC1 of that size, >= 0.
cv::Mat OffWalkableDensity(const cv::Mat& walkable, const cv::Mat& obstacle,
                           double sigma_px);

// Pixel counts of one layer.
struct LayerStats {
  int64_t positive = 0;
  int64_t negative = 0;
  int64_t unlabelled = 0;

  int64_t total() const { return positive + negative + unlabelled; }
  // Returns (positive + negative) / total, or 0 for an empty layer.
  double labelled_fraction() const;
};

// Returns the spec in the JSON value of "labels". INVALID_ARGUMENT with the
// JSON path (e.g. "labels.walkable[1].positive: ...") on unknown keys, wrong
// types, a source with both or neither of "mask" / "polygons", or a mask
// source with no value list.
absl::StatusOr<LabelSpec> ParseLabelSpec(const nlohmann::json& labels);

// Returns the JSON value that ParseLabelSpec reads back to `spec`.
nlohmann::json LabelSpecToJson(const LabelSpec& spec);

// Builds the layers of `spec` for a reference image of `image_size`. Source
// paths are joined to `data_root`. Masks must be single-channel 8- or 16-bit
// images; a mask or polygon file larger than image_size is cropped to its
// top-left image_size part, a smaller one is INVALID_ARGUMENT. NOT_FOUND
// (naming the file) if a source cannot be read; INVALID_ARGUMENT for bad
// options or a polygon file without a section for the type it is listed for.
absl::StatusOr<LabelLayers> BuildLabels(const LabelSpec& spec,
                                        const std::string& data_root,
                                        cv::Size image_size,
                                        const LabelOptions& options = {});

// Returns the counts of a CV_8SC1 layer (values other than 1 and -1 count as
// unlabelled). An empty layer or one of another type gives all zeros.
LayerStats ComputeLayerStats(const cv::Mat& layer);

// Returns e.g. "+12034 (4.1%) -50123 (17.0%) unlabelled 231843 (78.9%)".
std::string FormatLayerStats(const LayerStats& stats);

}  // namespace dcm::maps

#endif  // DCM_MAPS_LABELS_H_
