#include "serving/image_header.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "absl/strings/match.h"

namespace dcm::serving {
namespace {

std::string Encode(const cv::Mat& image, const std::string& ext,
                   const std::vector<int>& params = {}) {
  std::vector<uchar> bytes;
  EXPECT_TRUE(cv::imencode(ext, image, bytes, params));
  return std::string(bytes.begin(), bytes.end());
}

void ExpectInvalid(const std::string& bytes, const std::string& needle) {
  const absl::StatusOr<ImageHeader> h = ReadImageHeader(bytes);
  ASSERT_FALSE(h.ok()) << "accepted; expected: " << needle;
  EXPECT_EQ(h.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(h.status().message(), needle))
      << h.status().message() << "\nexpected to contain: " << needle;
}

TEST(ImageHeaderTest, PngOfEveryColourTypeOpenCvWrites) {
  struct Case {
    int type;
    int channels;
    int color_type;
  };
  for (const Case& c : {Case{CV_8UC1, 1, 0}, Case{CV_16UC1, 1, 0},
                        Case{CV_8UC3, 3, 2}, Case{CV_8UC4, 4, 6},
                        Case{CV_16UC3, 3, 2}}) {
    const cv::Mat image(37, 53, c.type, cv::Scalar::all(7));
    const absl::StatusOr<ImageHeader> h = ReadImageHeader(Encode(image, ".png"));
    ASSERT_TRUE(h.ok()) << h.status();
    EXPECT_EQ(h->format, ImageFormat::kPng);
    EXPECT_EQ(h->width, 53);
    EXPECT_EQ(h->height, 37);
    EXPECT_EQ(h->channels, c.channels);
    EXPECT_EQ(h->png_color_type, c.color_type);
  }
}

TEST(ImageHeaderTest, JpegBaselineProgressiveAndGrey) {
  cv::Mat colour(301, 123, CV_8UC3);
  cv::randu(colour, cv::Scalar::all(0), cv::Scalar::all(255));
  for (const std::vector<int>& params :
       {std::vector<int>{}, std::vector<int>{cv::IMWRITE_JPEG_PROGRESSIVE, 1},
        std::vector<int>{cv::IMWRITE_JPEG_OPTIMIZE, 1}}) {
    const absl::StatusOr<ImageHeader> h =
        ReadImageHeader(Encode(colour, ".jpg", params));
    ASSERT_TRUE(h.ok()) << h.status();
    EXPECT_EQ(h->format, ImageFormat::kJpeg);
    EXPECT_EQ(h->width, 123);
    EXPECT_EQ(h->height, 301);
    EXPECT_EQ(h->channels, 3);
  }
  const cv::Mat grey(40, 50, CV_8UC1, cv::Scalar(9));
  const absl::StatusOr<ImageHeader> g = ReadImageHeader(Encode(grey, ".jpg"));
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(g->channels, 1);
}

TEST(ImageHeaderTest, JpegWithLargeSegmentsAndFillBytesBeforeTheFrame) {
  const cv::Mat image(64, 80, CV_8UC3, cv::Scalar(1, 2, 3));
  const std::string jpeg = Encode(image, ".jpg");
  // SOI, an APP1 of 60000 bytes (an EXIF block, say), fill bytes, a COM.
  std::string app1 = "\xff\xe1";
  app1 += static_cast<char>(60000 >> 8);
  app1 += static_cast<char>(60000 & 0xff);
  app1 += std::string(60000 - 2, 'e');
  const std::string com = std::string("\xff\xff\xff\xfe\x00\x05" "abc", 9);
  const std::string bytes = jpeg.substr(0, 2) + app1 + com + jpeg.substr(2);
  const absl::StatusOr<ImageHeader> h = ReadImageHeader(bytes);
  ASSERT_TRUE(h.ok()) << h.status();
  EXPECT_EQ(h->width, 80);
  EXPECT_EQ(h->height, 64);
}

// A PNG of 32 x 32 whose IHDR is rewritten to `width` x `height`.
std::string PngClaiming(uint32_t width, uint32_t height) {
  std::string png = Encode(cv::Mat(32, 32, CV_8UC3, cv::Scalar::all(0)), ".png");
  for (int i = 0; i < 4; ++i) {
    png[16 + i] = static_cast<char>(width >> (24 - 8 * i));
    png[20 + i] = static_cast<char>(height >> (24 - 8 * i));
  }
  return png;
}

TEST(ImageHeaderTest, ReportsWhatTheHeaderClaimsWithoutDecoding) {
  // A small file claiming 60000 x 50000 px: the header says so, and no
  // decoder ran (the pixels would be 9 GB).
  const absl::StatusOr<ImageHeader> h = ReadImageHeader(PngClaiming(60000, 50000));
  ASSERT_TRUE(h.ok()) << h.status();
  EXPECT_EQ(h->width, 60000);
  EXPECT_EQ(h->height, 50000);
  ExpectInvalid(PngClaiming(0, 10), "0 x 10 px");
  ExpectInvalid(PngClaiming(0x80000000u, 10), "2^31-1");
}

TEST(ImageHeaderTest, OtherFormatsAndBrokenHeadersAreRefused) {
  const cv::Mat image(32, 32, CV_8UC3, cv::Scalar::all(5));
  ExpectInvalid(Encode(image, ".bmp"), "neither a PNG nor a JPEG");
  ExpectInvalid(Encode(image, ".tiff"), "neither a PNG nor a JPEG");
  ExpectInvalid("", "neither a PNG nor a JPEG");
  ExpectInvalid(std::string(100, 'x'), "neither a PNG nor a JPEG");
  const std::string png = Encode(image, ".png");
  for (size_t n = 8; n < 29; ++n) ExpectInvalid(png.substr(0, n), "PNG truncated");
  std::string bad_color = png;
  bad_color[25] = 5;
  ExpectInvalid(bad_color, "colour type 5");
  std::string bad_depth = png;
  bad_depth[24] = 4;  // RGB at 4 bits
  ExpectInvalid(bad_depth, "bit depth 4");
  std::string not_ihdr = png;
  not_ihdr[12] = 'X';
  ExpectInvalid(not_ihdr, "IHDR");

  const std::string jpeg = Encode(image, ".jpg");
  for (size_t n : {3, 4, 5, 10, 20}) ExpectInvalid(jpeg.substr(0, n), "JPEG");
  // SOS (or EOI) before any SOFn.
  ExpectInvalid(std::string("\xff\xd8\xff\xda\x00\x02", 6), "before the frame header");
  ExpectInvalid(std::string("\xff\xd8\xff\xd9", 4), "before the frame header");
  // A segment whose length runs past the end.
  ExpectInvalid(std::string("\xff\xd8\xff\xe0\xff\xff\x00", 7), "truncated");
  ExpectInvalid(std::string("\xff\xd8\xff\xe0\x00\x01", 6), "segment length 1");
  // A baseline frame with height 0 (defined later by DNL).
  ExpectInvalid(std::string("\xff\xd8\xff\xc0\x00\x0b\x08\x00\x00\x00\x10\x01\x01\x11\x00", 15),
                "DNL");
  // Two components: neither grey nor colour.
  ExpectInvalid(std::string("\xff\xd8\xff\xc0\x00\x0e\x08\x00\x10\x00\x10\x02"
                            "\x01\x11\x00\x02\x11\x00", 18),
                "2 components");
}

}  // namespace
}  // namespace dcm::serving
