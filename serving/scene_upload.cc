#include "serving/scene_upload.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/homography.h"
#include "maps/polygons.h"
#include "serving/image_header.h"
#include "store/manifest.h"

namespace dcm::serving {
namespace {

absl::Status Invalid(absl::string_view field, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", what));
}

// Decodes `bytes` with `flags`; an empty Mat when OpenCV cannot (it throws
// on some corrupt inputs).
cv::Mat Decode(const std::string& bytes, int flags) {
  try {
    const cv::Mat buf(1, static_cast<int>(bytes.size()), CV_8UC1,
                      const_cast<char*>(bytes.data()));
    return cv::imdecode(buf, flags);
  } catch (const cv::Exception&) {
    return cv::Mat();
  }
}

bool IsPng(const std::string& bytes) {
  return bytes.size() >= 8 && bytes.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0;
}

std::array<double, 2> Apply(const std::array<double, 9>& h, double x, double y) {
  const double w = h[6] * x + h[7] * y + h[8];
  return {(h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w};
}

}  // namespace

double PixelsPerMetre(const std::array<double, 9>& h, double x, double y) {
  const auto p = Apply(h, x, y), px = Apply(h, x + 1, y), py = Apply(h, x, y + 1);
  const double dx = std::hypot(px[0] - p[0], px[1] - p[1]);
  const double dy = std::hypot(py[0] - p[0], py[1] - p[1]);
  return 2.0 / (dx + dy);
}

double DerivedUploadScale(const std::array<double, 9>& world_from_pixel,
                          int64_t height, int64_t width,
                          const std::vector<SceneInfo>& trained) {
  double sum = 0;
  int n = 0;
  for (const SceneInfo& t : trained) {
    if (!t.world_from_pixel) continue;
    const double ppm =
        PixelsPerMetre(*t.world_from_pixel, t.width / 2.0, t.height / 2.0);
    if (std::isfinite(ppm) && ppm > 0) sum += t.scale / ppm, ++n;
  }
  const double metres_per_unit = n > 0 ? sum / n : 0.5;
  return PixelsPerMetre(world_from_pixel, width / 2.0, height / 2.0) *
         metres_per_unit;
}

absl::StatusOr<PreparedUpload> PrepareUpload(const SceneUpload& upload) {
  if (!store::IsValidSceneName(upload.scene)) {
    return Invalid("scene", absl::StrCat("'", upload.scene,
                                         "' is not a valid scene name (1-64 of "
                                         "[A-Za-z0-9_.-], starting with a "
                                         "letter or digit)"));
  }
  PreparedUpload out;
  if (upload.image_bytes.empty()) return Invalid("image", "empty");
  if (upload.image_bytes.size() > kMaxUploadBytes)
    return Invalid("image", absl::StrCat("larger than ", kMaxUploadBytes, " bytes"));
  // The header first: nothing is decoded (or allocated for pixels) for an
  // image of another type or beyond the size limits.
  const absl::StatusOr<ImageHeader> header = ReadImageHeader(upload.image_bytes);
  if (!header.ok()) return Invalid("image", header.status().message());
  if (header->width > kMaxUploadSide || header->height > kMaxUploadSide ||
      header->width < kMinUploadSide || header->height < kMinUploadSide) {
    return Invalid("image", absl::StrCat(header->width, " x ", header->height,
                                         " px: each side must be in [",
                                         kMinUploadSide, ", ", kMaxUploadSide,
                                         "]"));
  }
  const cv::Mat bgr = Decode(upload.image_bytes, cv::IMREAD_COLOR);
  if (bgr.empty() || bgr.type() != CV_8UC3)
    return Invalid("image", "cannot decode (PNG or JPEG expected)");
  // A JPEG's EXIF orientation may swap the sides.
  const bool same = bgr.cols == header->width && bgr.rows == header->height;
  const bool swapped = header->format == ImageFormat::kJpeg &&
                       bgr.cols == header->height && bgr.rows == header->width;
  if (!same && !swapped) {
    return Invalid("image", absl::StrCat("decoded as ", bgr.cols, " x ",
                                         bgr.rows, " px, its header says ",
                                         header->width, " x ", header->height));
  }
  out.height = bgr.rows;
  out.width = bgr.cols;
  const size_t plane = static_cast<size_t>(bgr.rows) * bgr.cols;
  out.rgb.resize(3 * plane);
  for (int r = 0; r < bgr.rows; ++r) {
    const uint8_t* row = bgr.ptr<uint8_t>(r);
    for (int c = 0; c < bgr.cols; ++c) {
      const size_t i = static_cast<size_t>(r) * bgr.cols + c;
      const uint8_t* p = row + 3 * c;
      out.rgb[i] = p[2] / 255.0f;  // R, as trainer/training_data.cc
      out.rgb[plane + i] = p[1] / 255.0f;
      out.rgb[2 * plane + i] = p[0] / 255.0f;
    }
  }
  std::vector<uint8_t> png;
  if (!cv::imencode(".png", bgr, png)) return Invalid("image", "cannot re-encode");
  out.png.assign(png.begin(), png.end());

  if (upload.world_from_pixel) {
    const std::array<double, 9>& m = *upload.world_from_pixel;
    Eigen::Matrix3d h;
    for (int i = 0; i < 9; ++i) {
      if (!std::isfinite(m[i])) return Invalid("world_from_pixel", "not finite");
      h(i / 3, i % 3) = m[i];
    }
    absl::StatusOr<Homography> hom =
        Homography::FromWorldFromPixel(h, PixelOrder::kColRow);
    if (!hom.ok()) return Invalid("world_from_pixel", hom.status().message());
    const double ppm = PixelsPerMetre(m, out.width / 2.0, out.height / 2.0);
    if (!std::isfinite(ppm) || ppm <= 0)
      return Invalid("world_from_pixel", "degenerate at the image centre");
    out.world_from_pixel = m;
  }
  if (!std::isfinite(upload.scale) || upload.scale < 0)
    return Invalid("scale", "must be a finite number >= 0");
  if (upload.scale != 0 &&
      (upload.scale < kMinUploadScale || upload.scale > kMaxUploadScale)) {
    return Invalid("scale", absl::StrCat(upload.scale,
                                         " pixels per unit is outside [",
                                         kMinUploadScale, ", ", kMaxUploadScale,
                                         "]"));
  }
  if (upload.scale == 0 && !upload.world_from_pixel)
    return Invalid("scale", "required (> 0) without world_from_pixel");
  out.scale = upload.scale;

  switch (upload.label_format) {
    case SceneUpload::LabelFormat::kNone:
      if (!upload.label_bytes.empty())
        return Invalid("labels", "bytes given without a format");
      break;
    case SceneUpload::LabelFormat::kPng: {
      if (!IsPng(upload.label_bytes)) return Invalid("labels", "not a PNG");
      const absl::StatusOr<ImageHeader> lh = ReadImageHeader(upload.label_bytes);
      if (!lh.ok()) return Invalid("labels", lh.status().message());
      if (lh->png_color_type != 0)
        return Invalid("labels", "expected a single-channel PNG");
      if (lh->height != out.height || lh->width != out.width) {
        return Invalid("labels", absl::StrCat("image is ", lh->width, " x ",
                                              lh->height, ", the scene ",
                                              out.width, " x ", out.height));
      }
      const cv::Mat labels = Decode(upload.label_bytes, cv::IMREAD_UNCHANGED);
      if (labels.empty()) return Invalid("labels", "cannot decode the PNG");
      if (labels.channels() != 1)
        return Invalid("labels", "expected a single-channel PNG");
      if (labels.rows != out.height || labels.cols != out.width) {
        return Invalid("labels", absl::StrCat("image is ", labels.cols, " x ",
                                              labels.rows, ", the scene ",
                                              out.width, " x ", out.height));
      }
      out.labels_file = "labels.png";
      out.labels_bytes = upload.label_bytes;
      break;
    }
    case SceneUpload::LabelFormat::kPolygonsJson: {
      const nlohmann::json j =
          nlohmann::json::parse(upload.label_bytes, nullptr, false);
      if (j.is_discarded()) return Invalid("labels", "not JSON");
      absl::StatusOr<maps::PolygonAnnotation> a =
          maps::ParsePolygonAnnotation(j, "labels");
      if (!a.ok()) return absl::InvalidArgumentError(a.status().message());
      if (a->image_size.width != out.width || a->image_size.height != out.height) {
        return Invalid("labels", absl::StrCat("image_size is ", a->image_size.width,
                                              " x ", a->image_size.height,
                                              ", the scene ", out.width, " x ",
                                              out.height));
      }
      out.labels_file = "labels.json";
      out.labels_bytes = upload.label_bytes;
      break;
    }
  }
  return out;
}

}  // namespace dcm::serving
