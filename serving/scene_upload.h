// Validation and decoding of an uploaded scene (ModelManager::UploadScene)
// with OpenCV; no LibTorch. Errors are INVALID_ARGUMENT whose message
// starts with the field: "scene", "image", "world_from_pixel", "scale",
// "labels".
#ifndef DCM_SERVING_SCENE_UPLOAD_H_
#define DCM_SERVING_SCENE_UPLOAD_H_

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "serving/model_manager.h"

namespace dcm::serving {

// Largest accepted image side and encoded size; smallest side (MapEncoder_R
// has stride 32). 2048: measured with the paper-size model on this 2-core
// machine, busy, an upload of 2048 x 2048 takes ~44 s and ~1 GB peak
// resident, 4096 x 4096 about four times both (server/README.md "Uploads");
// the dcm CLI's upload deadline (client/commands.h) covers 2048 with room.
inline constexpr int kMaxUploadSide = 2048;
inline constexpr int kMinUploadSide = 32;
inline constexpr size_t kMaxUploadBytes = 64u << 20;
// Accepted scales, given or derived from the homography, in pixels per
// normalised unit (the trained scenes': about 10-40). Beyond them the
// normalised tracks overflow: a scale of 5.8e164 encoded, published, and
// failed its warm-up with a non-finite prediction (fuzz/
// upload_stream_fuzzer).
inline constexpr double kMinUploadScale = 0.01;
inline constexpr double kMaxUploadScale = 10000;

struct PreparedUpload {
  int64_t height = 0;
  int64_t width = 0;
  // [3][height][width] RGB in [0, 1] (byte / 255, as the trainer does).
  std::vector<float> rgb;
  // The image re-encoded as PNG (stored as image.png).
  std::string png;
  std::optional<std::array<double, 9>> world_from_pixel;
  // The upload's scale (> 0), or 0 when it is to be derived.
  double scale = 0;
  // "labels.png" or "labels.json" with its bytes; empty name = none.
  std::string labels_file;
  std::string labels_bytes;
};

// Checks and decodes `upload`: a valid store scene name; the image is a PNG
// or JPEG whose header (serving/image_header.h, read before any pixel is
// decoded) says at most kMaxUploadSide and at least kMinUploadSide a side,
// and it decodes to that size; world_from_pixel has 9 finite values and is invertible; scale is
// 0 (derive it; needs a homography) or in [kMinUploadScale, kMaxUploadScale]; a PNG label image has the
// image's size and one channel; a polygon file parses (docs/labels.md) and
// its image_size is the image's. A PNG label image's header is checked
// (grey, the image's size) before it is decoded.
absl::StatusOr<PreparedUpload> PrepareUpload(const SceneUpload& upload);

// Pixels per metre of `world_from_pixel` at pixel (x, y): 1 / the mean
// length in metres of one-pixel steps along x and y.
double PixelsPerMetre(const std::array<double, 9>& world_from_pixel, double x,
                      double y);

// The scale (pixels per normalised unit) of an uploaded scene that gives
// none: its pixels per metre at the image centre times the trained scenes'
// mean metres per unit (each one's scale / its pixels per metre at its
// centre; trained scenes without a homography are skipped); 0.5 m per unit
// when none has one. ModelManager::UploadScene and the trainer's
// leave-one-scene-out evaluation (trainer/uploaded_map.h) use it.
double DerivedUploadScale(const std::array<double, 9>& world_from_pixel,
                          int64_t height, int64_t width,
                          const std::vector<SceneInfo>& trained);

}  // namespace dcm::serving

#endif  // DCM_SERVING_SCENE_UPLOAD_H_
