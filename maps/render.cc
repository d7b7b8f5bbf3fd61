#include "maps/render.h"

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string_view>

#include "absl/strings/str_cat.h"
#include "common/file.h"
#include "maps/cv_call.h"

namespace dcm::maps {
namespace {

// Subpixel precision of drawn coordinates: 1/16 pixel.
constexpr int kDrawShift = 4;

cv::Point ToFixed(Point2 p) {
  return cv::Point(static_cast<int>(std::lround(p.x * (1 << kDrawShift))),
                   static_cast<int>(std::lround(p.y * (1 << kDrawShift))));
}

// Points further out than this are not drawn (fixed-point overflow).
bool Drawable(Point2 p) {
  return IsFinite(p) && std::abs(p.x) < 1e7 && std::abs(p.y) < 1e7;
}

}  // namespace

absl::StatusOr<cv::Mat> RenderLabelLayer(const cv::Mat& reference,
                                         const cv::Mat& layer,
                                         const RenderOptions& options) {
  if (reference.empty() ||
      (reference.type() != CV_8UC3 && reference.type() != CV_8UC1)) {
    return absl::InvalidArgumentError(
        "RenderLabelLayer: reference must be CV_8UC3 or CV_8UC1");
  }
  if (layer.type() != CV_8SC1 || layer.size() != reference.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "RenderLabelLayer: layer must be CV_8SC1 of the reference size ",
        reference.cols, "x", reference.rows, ", got type ", layer.type(),
        " size ", layer.cols, "x", layer.rows));
  }
  return internal::CvCall("RenderLabelLayer", [&]() -> absl::StatusOr<cv::Mat> {
    cv::Mat bgr;
    if (reference.channels() == 1) {
      cv::cvtColor(reference, bgr, cv::COLOR_GRAY2BGR);
    } else {
      bgr = reference;
    }
    cv::Mat out;
    bgr.convertTo(out, CV_8UC3, options.dim);
    const double keep = 1.0 - options.alpha;
    for (int r = 0; r < out.rows; ++r) {
      const schar* labels = layer.ptr<schar>(r);
      cv::Vec3b* pixels = out.ptr<cv::Vec3b>(r);
      for (int c = 0; c < out.cols; ++c) {
        if (labels[c] != 1 && labels[c] != -1) continue;
        const cv::Scalar& colour =
            labels[c] == 1 ? options.positive_bgr : options.negative_bgr;
        for (int k = 0; k < 3; ++k) {
          pixels[c][k] = cv::saturate_cast<uchar>(keep * pixels[c][k] +
                                                  options.alpha * colour[k]);
        }
      }
    }
    return out;
  });
}

absl::Status WritePng(const std::string& path, const cv::Mat& image) {
  return internal::CvCall(
      absl::StrCat("WritePng(", path, ")"), [&]() -> absl::Status {
        std::vector<uchar> bytes;
        if (image.empty() || !cv::imencode(".png", image, bytes)) {
          return absl::InvalidArgumentError(
              absl::StrCat("cannot encode PNG for ", path));
        }
        return WriteFileAtomically(
            path, std::string_view(reinterpret_cast<const char*>(bytes.data()),
                                   bytes.size()));
      });
}

absl::Status DrawTracks(cv::Mat* image,
                        const std::vector<std::vector<Point2>>& tracks,
                        const cv::Scalar& color, const TrackStyle& style) {
  if (image == nullptr || image->empty() ||
      (image->type() != CV_8UC3 && image->type() != CV_8UC1)) {
    return absl::InvalidArgumentError(
        "DrawTracks: image must be a non-empty CV_8UC3 or CV_8UC1");
  }
  if (style.thickness < 1 || style.point_radius < 0) {
    return absl::InvalidArgumentError(
        "DrawTracks: thickness must be >= 1, point_radius >= 0");
  }
  const int line_type = style.antialias ? cv::LINE_AA : cv::LINE_8;
  return internal::CvCall("DrawTracks", [&]() -> absl::Status {
    for (const std::vector<Point2>& track : tracks) {
      for (size_t i = 0; i < track.size(); ++i) {
        if (!Drawable(track[i])) continue;
        const bool prev = i > 0 && Drawable(track[i - 1]);
        const bool next = i + 1 < track.size() && Drawable(track[i + 1]);
        if (next) {
          cv::line(*image, ToFixed(track[i]), ToFixed(track[i + 1]), color,
                   style.thickness, line_type, kDrawShift);
        } else if (!prev) {  // An isolated point.
          cv::line(*image, ToFixed(track[i]), ToFixed(track[i]), color,
                   style.thickness, line_type, kDrawShift);
        }
        if (style.point_radius > 0) {
          cv::circle(*image, ToFixed(track[i]), style.point_radius << kDrawShift,
                     color, cv::FILLED, line_type, kDrawShift);
        }
      }
    }
    return absl::OkStatus();
  });
}

}  // namespace dcm::maps
