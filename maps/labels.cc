#include "maps/labels.h"

#include <filesystem>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/rng.h"
#include "common/status.h"
#include "maps/cv_call.h"
#include "maps/polygons.h"

namespace dcm::maps {
namespace {

// The three regions of one source, CV_8UC1 0/255 masks of the image size.
struct Regions {
  cv::Mat positive;
  cv::Mat negative;
  cv::Mat unlabelled;
};

std::string SizeString(cv::Size s) {
  return absl::StrCat(s.width, "x", s.height);
}

absl::Status CheckOptions(const LabelOptions& options, cv::Size image_size) {
  if (image_size.width < 1 || image_size.height < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("BuildLabels: empty image size ", SizeString(image_size)));
  }
  if (options.margin_px < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "BuildLabels: margin_px must be >= 0, got ", options.margin_px));
  }
  if (!(options.coverage >= 0.0 && options.coverage <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "BuildLabels: coverage must be in [0, 1], got ", options.coverage));
  }
  if (options.tile_px < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "BuildLabels: tile_px must be >= 1, got ", options.tile_px));
  }
  return absl::OkStatus();
}

// Returns a 0/255 mask of the pixels of `mask` whose value is in `set`.
cv::Mat SelectValues(const cv::Mat& mask, const ValueSet& set) {
  const int levels = mask.depth() == CV_8U ? 256 : 65536;
  std::vector<uchar> lut(levels, 0);
  for (int v = 0; v < levels; ++v) lut[v] = set.Contains(v) ? 255 : 0;
  cv::Mat out(mask.size(), CV_8UC1);
  for (int r = 0; r < mask.rows; ++r) {
    uchar* dst = out.ptr<uchar>(r);
    if (mask.depth() == CV_8U) {
      const uchar* src = mask.ptr<uchar>(r);
      for (int c = 0; c < mask.cols; ++c) dst[c] = lut[src[c]];
    } else {
      const uint16_t* src = mask.ptr<uint16_t>(r);
      for (int c = 0; c < mask.cols; ++c) dst[c] = lut[src[c]];
    }
  }
  return out;
}

absl::StatusOr<Regions> MaskRegions(const LabelSource& source,
                                    const std::string& file,
                                    const std::string& where, cv::Size size) {
  const cv::Mat mask = cv::imread(file, cv::IMREAD_UNCHANGED);
  if (mask.empty()) {
    return absl::NotFoundError(
        absl::StrCat(where, ": cannot read mask ", file));
  }
  if (mask.channels() != 1 ||
      (mask.depth() != CV_8U && mask.depth() != CV_16U)) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": mask ", file,
                     " must be a single-channel 8- or 16-bit image, has ",
                     mask.channels(), " channel(s) of depth ", mask.depth()));
  }
  if (mask.cols < size.width || mask.rows < size.height) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": mask ", file, " is ", SizeString(mask.size()),
                     ", smaller than the reference image ", SizeString(size)));
  }
  const cv::Mat cropped = mask(cv::Rect(cv::Point(0, 0), size));
  return Regions{SelectValues(cropped, source.positive),
                 SelectValues(cropped, source.negative),
                 SelectValues(cropped, source.unlabelled)};
}

absl::StatusOr<Regions> PolygonRegions(LabelType type, const std::string& file,
                                       const std::string& where,
                                       cv::Size size) {
  ASSIGN_OR_RETURN(PolygonAnnotation annotation, ReadPolygonFile(file));
  const std::optional<PolygonLabels>& labels =
      type == LabelType::kWalkable ? annotation.walkable : annotation.obstacle;
  if (!labels) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": polygon file ", file, " has no \"",
                     LabelTypeName(type), "\" section"));
  }
  if (annotation.image_size.width < size.width ||
      annotation.image_size.height < size.height) {
    return absl::InvalidArgumentError(absl::StrCat(
        where, ": polygon file ", file, " is for a ",
        SizeString(annotation.image_size),
        " image, smaller than the reference image ", SizeString(size)));
  }
  Regions regions;
  ASSIGN_OR_RETURN(regions.positive, RasterisePolygons(labels->positive, size));
  ASSIGN_OR_RETURN(regions.negative, RasterisePolygons(labels->negative, size));
  ASSIGN_OR_RETURN(regions.unlabelled,
                   RasterisePolygons(labels->unlabelled, size));
  return regions;
}

// Clears the 8-connected components of the 0/255 `region` that touch the
// image edge.
void KeepEnclosed(cv::Mat* region) {
  cv::Mat components;
  const int count = cv::connectedComponents(*region, components, 8, CV_32S);
  std::vector<uchar> touches(count, 0);
  const int last_row = region->rows - 1;
  const int last_col = region->cols - 1;
  for (int r = 0; r <= last_row; ++r) {
    const int* row = components.ptr<int>(r);
    if (r == 0 || r == last_row) {
      for (int c = 0; c <= last_col; ++c) touches[row[c]] = 1;
    } else {
      touches[row[0]] = 1;
      touches[row[last_col]] = 1;
    }
  }
  for (int r = 0; r <= last_row; ++r) {
    const int* labels = components.ptr<int>(r);
    uchar* pixels = region->ptr<uchar>(r);
    for (int c = 0; c <= last_col; ++c) {
      if (touches[labels[c]]) pixels[c] = 0;
    }
  }
}

cv::Mat Disc(int radius) {
  return cv::getStructuringElement(cv::MORPH_ELLIPSE,
                                   cv::Size(2 * radius + 1, 2 * radius + 1));
}

// Moves the source's boundary band into its unlabelled region: the pixels
// whose disc of radius `margin` meets two of the source's regions (positive,
// negative, unlabelled, neither). Outside the image nothing changes, so the
// image edge is no boundary.
void ApplyMargin(int margin, Regions* regions) {
  if (margin == 0) return;
  const cv::Mat disc = Disc(margin);
  const cv::Point anchor(-1, -1);
  cv::Mat band(regions->positive.size(), CV_8UC1, cv::Scalar(0));
  for (const cv::Mat* region :
       {&regions->positive, &regions->negative, &regions->unlabelled}) {
    cv::Mat grown, shrunk;
    cv::dilate(*region, grown, disc, anchor, 1, cv::BORDER_CONSTANT,
               cv::Scalar(0));
    cv::erode(*region, shrunk, disc, anchor, 1, cv::BORDER_CONSTANT,
              cv::Scalar(255));
    band |= grown & ~shrunk;
  }
  regions->positive &= ~band;
  regions->negative &= ~band;
  regions->unlabelled |= band;
}

// Returns 255 inside round(coverage * n) of the n tiles, chosen by a seeded
// Fisher-Yates shuffle.
cv::Mat KeptTiles(cv::Size size, const LabelOptions& options) {
  const int nx = (size.width + options.tile_px - 1) / options.tile_px;
  const int ny = (size.height + options.tile_px - 1) / options.tile_px;
  std::vector<int> order(static_cast<size_t>(nx) * ny);
  std::iota(order.begin(), order.end(), 0);
  Rng rng(options.seed);
  for (size_t i = order.size(); i > 1; --i) {
    std::swap(order[i - 1], order[rng.UniformInt(i)]);
  }
  const size_t keep =
      static_cast<size_t>(std::llround(options.coverage * order.size()));
  cv::Mat out(size, CV_8UC1, cv::Scalar(0));
  for (size_t k = 0; k < keep; ++k) {
    const int tx = order[k] % nx;
    const int ty = order[k] / nx;
    const cv::Rect tile(tx * options.tile_px, ty * options.tile_px,
                        options.tile_px, options.tile_px);
    out(tile & cv::Rect(cv::Point(0, 0), size)).setTo(255);
  }
  return out;
}

absl::StatusOr<cv::Mat> BuildLayer(LabelType type, const LabelSpec& spec,
                                   const std::string& data_root, cv::Size size,
                                   const LabelOptions& options) {
  cv::Mat any_positive(size, CV_8UC1, cv::Scalar(0));
  cv::Mat any_negative = any_positive.clone();
  cv::Mat any_unlabelled = any_positive.clone();
  const std::vector<LabelSource>& sources = spec.sources(type);
  for (size_t i = 0; i < sources.size(); ++i) {
    const LabelSource& source = sources[i];
    const std::string where =
        absl::StrCat("labels.", LabelTypeName(type), "[", i, "]");
    const std::string file =
        (std::filesystem::path(data_root) / source.path).string();
    Regions regions;
    if (source.kind == LabelSource::Kind::kMask) {
      ASSIGN_OR_RETURN(regions, MaskRegions(source, file, where, size));
    } else {
      ASSIGN_OR_RETURN(regions, PolygonRegions(type, file, where, size));
    }
    if (source.enclosed) {
      KeepEnclosed(&regions.positive);
      KeepEnclosed(&regions.negative);
      KeepEnclosed(&regions.unlabelled);
    }
    const int margin = source.margin_px.value_or(options.margin_px);
    if (margin < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": negative margin_px"));
    }
    ApplyMargin(margin, &regions);
    cv::bitwise_or(any_positive, regions.positive, any_positive);
    cv::bitwise_or(any_negative, regions.negative, any_negative);
    cv::bitwise_or(any_unlabelled, regions.unlabelled, any_unlabelled);
  }
  // Conflicts and vetoes: a pixel may carry at most one label.
  const cv::Mat blocked = (any_positive & any_negative) | any_unlabelled;
  cv::Mat layer(size, CV_8SC1, cv::Scalar(0));
  layer.setTo(1, any_positive & ~blocked);
  layer.setTo(-1, any_negative & ~blocked);
  return layer;
}

}  // namespace

const char* LabelTypeName(LabelType type) {
  return type == LabelType::kWalkable ? "walkable" : "obstacle";
}

const std::vector<LabelSource>& LabelSpec::sources(LabelType type) const {
  return type == LabelType::kWalkable ? walkable : obstacle;
}

const cv::Mat& LabelLayers::layer(LabelType type) const {
  return type == LabelType::kWalkable ? walkable : obstacle;
}

double LayerStats::labelled_fraction() const {
  return total() == 0 ? 0.0
                      : static_cast<double>(positive + negative) / total();
}

absl::StatusOr<LabelLayers> BuildLabels(const LabelSpec& spec,
                                        const std::string& data_root,
                                        cv::Size image_size,
                                        const LabelOptions& options) {
  RETURN_IF_ERROR(CheckOptions(options, image_size));
  return internal::CvCall("BuildLabels", [&]() -> absl::StatusOr<LabelLayers> {
    LabelLayers layers;
    layers.kept_tiles = KeptTiles(image_size, options);
    ASSIGN_OR_RETURN(
        layers.walkable,
        BuildLayer(LabelType::kWalkable, spec, data_root, image_size, options));
    ASSIGN_OR_RETURN(
        layers.obstacle,
        BuildLayer(LabelType::kObstacle, spec, data_root, image_size, options));
    layers.walkable.setTo(0, layers.kept_tiles == 0);
    layers.obstacle.setTo(0, layers.kept_tiles == 0);
    return layers;
  });
}

LayerStats ComputeLayerStats(const cv::Mat& layer) {
  LayerStats stats;
  if (layer.empty() || layer.type() != CV_8SC1) return stats;
  for (int r = 0; r < layer.rows; ++r) {
    const schar* row = layer.ptr<schar>(r);
    for (int c = 0; c < layer.cols; ++c) {
      if (row[c] == 1) {
        ++stats.positive;
      } else if (row[c] == -1) {
        ++stats.negative;
      } else {
        ++stats.unlabelled;
      }
    }
  }
  return stats;
}

std::string FormatLayerStats(const LayerStats& stats) {
  const double total =
      stats.total() == 0 ? 1.0 : static_cast<double>(stats.total());
  return absl::StrFormat("+%d (%.1f%%) -%d (%.1f%%) unlabelled %d (%.1f%%)",
                         stats.positive, 100.0 * stats.positive / total,
                         stats.negative, 100.0 * stats.negative / total,
                         stats.unlabelled, 100.0 * stats.unlabelled / total);
}

cv::Mat OffWalkableDensity(const cv::Mat& walkable, const cv::Mat& obstacle,
                           double sigma_px) {
  cv::Mat w, o;
  walkable.convertTo(w, CV_32F);
  obstacle.convertTo(o, CV_32F);
  // 255 where not walkable.
  cv::Mat off = (w < 0) | (o > 0);
  cv::Mat blurred;
  off.convertTo(blurred, CV_32F, 1.0 / 255);
  cv::GaussianBlur(blurred, blurred, cv::Size(0, 0), sigma_px, sigma_px,
                   cv::BORDER_CONSTANT);
  cv::Mat depth;
  cv::distanceTransform(off, depth, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
  return blurred + depth / (4 * sigma_px);
}

}  // namespace dcm::maps
