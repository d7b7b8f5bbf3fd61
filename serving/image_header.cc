// Why parse the headers here: OpenCV 4.6's imgcodecs (what Debian 12 ships)
// has no public header-only query. cv::imdecode always decodes every pixel
// (its ImageDecoder::readHeader is internal and not exported), so checking
// an upload's size after imdecode means a 100-byte PNG that claims
// 60000 x 60000 pixels is allocated (up to OpenCV's 2^30-pixel default
// limit, ~3 GB of BGR) before it is refused. libpng and libjpeg could read
// only the headers, but they would be two more direct dependencies with
// setjmp/longjmp error handling, for what is a fixed 25-byte prefix in PNG
// (signature + IHDR, ISO/IEC 15948 section 11.2.2) and a walk over
// length-prefixed marker segments up to the first SOFn in JPEG (ITU-T T.81
// B.1.1, B.2.2). Both formats have been stable for decades; the parser is
// fuzzed (fuzz/image_header_fuzzer.cc). The decoders still run afterwards
// and the decoded size is checked again against the header's.
#include "serving/image_header.h"

#include "absl/strings/str_cat.h"

namespace dcm::serving {
namespace {

absl::Status Invalid(absl::string_view what) {
  return absl::InvalidArgumentError(what);
}

uint32_t Be32(absl::string_view b, size_t at) {
  return (uint32_t{static_cast<uint8_t>(b[at])} << 24) |
         (uint32_t{static_cast<uint8_t>(b[at + 1])} << 16) |
         (uint32_t{static_cast<uint8_t>(b[at + 2])} << 8) |
         uint32_t{static_cast<uint8_t>(b[at + 3])};
}

uint32_t Be16(absl::string_view b, size_t at) {
  return (uint32_t{static_cast<uint8_t>(b[at])} << 8) |
         uint32_t{static_cast<uint8_t>(b[at + 1])};
}

constexpr absl::string_view kPngSignature("\x89PNG\r\n\x1a\n", 8);

absl::StatusOr<ImageHeader> ReadPng(absl::string_view b) {
  // Signature (8), IHDR length (4) = 13, "IHDR" (4), width (4), height (4),
  // bit depth, colour type, compression, filter, interlace (1 each), CRC.
  if (b.size() < 8 + 8 + 13)
    return Invalid(absl::StrCat("PNG truncated in its header (", b.size(),
                                " bytes)"));
  if (Be32(b, 8) != 13 || b.substr(12, 4) != "IHDR")
    return Invalid("PNG without an IHDR chunk first");
  const uint32_t width = Be32(b, 16), height = Be32(b, 20);
  if (width == 0 || height == 0 || width > 0x7fffffffu || height > 0x7fffffffu)
    return Invalid(absl::StrCat("PNG header says ", width, " x ", height,
                                " px (each side must be 1..2^31-1)"));
  const int depth = static_cast<uint8_t>(b[24]);
  const int color = static_cast<uint8_t>(b[25]);
  bool depth_ok = false;
  int channels = 0;
  switch (color) {
    case 0:
      depth_ok = depth == 1 || depth == 2 || depth == 4 || depth == 8 ||
                 depth == 16;
      channels = 1;
      break;
    case 3:
      depth_ok = depth == 1 || depth == 2 || depth == 4 || depth == 8;
      channels = 3;
      break;
    case 2:
    case 4:
    case 6:
      depth_ok = depth == 8 || depth == 16;
      channels = color == 2 ? 3 : color == 4 ? 2 : 4;
      break;
    default:
      return Invalid(absl::StrCat("PNG colour type ", color, " is not 0, 2, 3, 4 or 6"));
  }
  if (!depth_ok)
    return Invalid(absl::StrCat("PNG bit depth ", depth,
                                " is not allowed with colour type ", color));
  if (b[26] != 0 || b[27] != 0 || (b[28] != 0 && b[28] != 1))
    return Invalid("PNG compression, filter or interlace method unknown");
  return ImageHeader{.format = ImageFormat::kPng,
                     .width = width,
                     .height = height,
                     .channels = channels,
                     .png_color_type = color};
}

// SOF0..SOF15 except DHT (C4), JPG (C8) and DAC (CC).
bool IsStartOfFrame(int marker) {
  return marker >= 0xc0 && marker <= 0xcf && marker != 0xc4 &&
         marker != 0xc8 && marker != 0xcc;
}

absl::StatusOr<ImageHeader> ReadJpeg(absl::string_view b) {
  size_t at = 2;  // After SOI (FF D8).
  while (true) {
    // A marker: one or more FF fill bytes, then its code.
    if (at >= b.size() || static_cast<uint8_t>(b[at]) != 0xff)
      return Invalid(absl::StrCat("JPEG: no marker at byte ", at,
                                  " before the frame header (SOFn)"));
    while (at < b.size() && static_cast<uint8_t>(b[at]) == 0xff) ++at;
    if (at >= b.size()) return Invalid("JPEG truncated before its frame header");
    const int marker = static_cast<uint8_t>(b[at]);
    ++at;
    if (marker == 0x01 || (marker >= 0xd0 && marker <= 0xd7)) continue;  // No length.
    if (marker == 0xd8 || marker == 0xd9 || marker == 0xda || marker == 0x00)
      return Invalid(absl::StrCat("JPEG marker 0x", absl::Hex(marker),
                                  " before the frame header (SOFn)"));
    if (at + 2 > b.size()) return Invalid("JPEG truncated in a segment length");
    const size_t length = Be16(b, at);
    if (length < 2) return Invalid(absl::StrCat("JPEG segment length ", length));
    if (at + length > b.size())
      return Invalid(absl::StrCat("JPEG truncated: a segment of ", length,
                                  " bytes at byte ", at));
    if (IsStartOfFrame(marker)) {
      // Length, precision (1), height (2), width (2), components (1), then
      // 3 bytes per component.
      if (length < 8) return Invalid("JPEG frame header too short");
      const uint32_t height = Be16(b, at + 3), width = Be16(b, at + 5);
      const int components = static_cast<uint8_t>(b[at + 7]);
      if (height == 0 || width == 0)
        return Invalid(absl::StrCat(
            "JPEG frame header says ", width, " x ", height,
            " px (a height defined later by DNL is not supported)"));
      if (components != 1 && components != 3 && components != 4)
        return Invalid(absl::StrCat("JPEG with ", components,
                                    " components (1, 3 or 4 expected)"));
      if (length != 8 + 3 * static_cast<size_t>(components))
        return Invalid("JPEG frame header length disagrees with its components");
      return ImageHeader{.format = ImageFormat::kJpeg,
                         .width = width,
                         .height = height,
                         .channels = components};
    }
    at += length;
  }
}

}  // namespace

absl::StatusOr<ImageHeader> ReadImageHeader(absl::string_view bytes) {
  if (bytes.size() >= kPngSignature.size() &&
      bytes.substr(0, kPngSignature.size()) == kPngSignature)
    return ReadPng(bytes);
  if (bytes.size() >= 3 && static_cast<uint8_t>(bytes[0]) == 0xff &&
      static_cast<uint8_t>(bytes[1]) == 0xd8 &&
      static_cast<uint8_t>(bytes[2]) == 0xff)
    return ReadJpeg(bytes);
  return Invalid("neither a PNG nor a JPEG (by its first bytes)");
}

}  // namespace dcm::serving
