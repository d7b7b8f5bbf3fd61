// Format and size of an uploaded PNG or JPEG, read from its first bytes
// without decoding a pixel, so that an upload is refused before the decoder
// allocates width x height x channels bytes for it.
#ifndef DCM_SERVING_IMAGE_HEADER_H_
#define DCM_SERVING_IMAGE_HEADER_H_

#include <cstdint>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace dcm::serving {

enum class ImageFormat { kPng, kJpeg };

struct ImageHeader {
  ImageFormat format = ImageFormat::kPng;
  int64_t width = 0;   // > 0
  int64_t height = 0;  // > 0
  // Channels the file stores: PNG 1 (grey), 2 (grey + alpha), 3 (RGB or
  // palette), 4 (RGBA); JPEG its component count (1, 3 or 4).
  int channels = 0;
  // PNG colour type (0 grey, 2 RGB, 3 palette, 4 grey + alpha, 6 RGBA); -1
  // for JPEG.
  int png_color_type = -1;
};

// Reads the header of a PNG (signature + IHDR) or a baseline, extended,
// progressive or lossless JPEG (SOI, then the marker segments up to the
// first SOFn). INVALID_ARGUMENT, with a message that does not name a field
// (callers prefix theirs), for any other format, a truncated or inconsistent
// header, a zero dimension (also JPEG's DNL-defined height), and a PNG side
// above 2^31 - 1. Reads at most the bytes up to the end of the SOFn / IHDR;
// never allocates in proportion to the image. Thread-safe (a pure function).
absl::StatusOr<ImageHeader> ReadImageHeader(absl::string_view bytes);

}  // namespace dcm::serving

#endif  // DCM_SERVING_IMAGE_HEADER_H_
