#include "synth/render.h"

#include <algorithm>
#include <cmath>

#include "common/rng.h"

namespace dcm::synth {
namespace {

// Returns true on the one-pixel grid lines of period `period` metres.
bool OnGrid(double v, double period, double pixel) {
  return std::fmod(v, period) < pixel;
}

struct Colour {
  int b, g, r;
};

// Returns the untextured colour of `s` at scene point `p`, plus the noise
// amplitude to add.
Colour BaseColour(Surface s, Point2 p, const Layout& layout, double pixel,
                  int tint, int* noise) {
  *noise = 5;
  switch (s) {
    case Surface::kPlaza:
      return OnGrid(p.x, 0.6, pixel) || OnGrid(p.y, 0.6, pixel)
                 ? Colour{128, 160, 178}
                 : Colour{150, 182, 200};
    case Surface::kSlowZone:
    case Surface::kPavement: {
      Colour c = OnGrid(p.x, 1.0, pixel) || OnGrid(p.y, 0.5, pixel)
                     ? Colour{148, 148, 146}
                     : Colour{168, 168, 164};
      if (s == Surface::kSlowZone) c.r += tint;
      return c;
    }
    case Surface::kCorridor:
      *noise = 10;
      return {112, 112, 108};
    case Surface::kDoorway:
      return OnGrid(p.y, 0.3, pixel) ? Colour{40, 55, 80} : Colour{50, 70, 100};
    case Surface::kBuilding:
      if (layout.shop_window().Contains(p)) return {205, 190, 140};
      return OnGrid(p.y, 0.5, pixel) ? Colour{55, 62, 115}
                                     : Colour{70, 80, 140};
    case Surface::kWall:
      return {128, 134, 138};
    case Surface::kHedge: {
      *noise = 18;
      const double blob = std::sin(p.x * 5.1) * std::sin(p.y * 4.3);
      return {45, static_cast<int>(110 + 25 * blob), 55};
    }
    case Surface::kKiosk: {
      const double rim =
          layout.kiosk_radius() - Distance(p, layout.kiosk_centre());
      return rim < 0.15 ? Colour{70, 40, 30} : Colour{115, 75, 50};
    }
  }
  return {0, 0, 0};
}

cv::Mat MapSurfaces(const cv::Mat& surfaces, bool (*keep)(Surface),
                    uint8_t on) {
  cv::Mat out(surfaces.size(), CV_8UC1);
  for (int r = 0; r < surfaces.rows; ++r) {
    for (int c = 0; c < surfaces.cols; ++c) {
      out.at<uint8_t>(r, c) =
          keep(static_cast<Surface>(surfaces.at<uint8_t>(r, c))) ? on : 0;
    }
  }
  return out;
}

}  // namespace

cv::Mat RasterizeSurfaces(const Layout& layout, int width, int height,
                          double pixels_per_metre) {
  cv::Mat out(height, width, CV_8UC1);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const Point2 p{c / pixels_per_metre, r / pixels_per_metre};
      out.at<uint8_t>(r, c) = static_cast<uint8_t>(layout.SurfaceAt(p));
    }
  }
  return out;
}

cv::Mat RenderReference(const cv::Mat& surfaces, const Layout& layout,
                        double pixels_per_metre, int slow_zone_tint,
                        uint64_t texture_seed) {
  Rng rng(texture_seed);
  const double pixel = 1.0 / pixels_per_metre;
  cv::Mat out(surfaces.size(), CV_8UC3);
  for (int r = 0; r < surfaces.rows; ++r) {
    for (int c = 0; c < surfaces.cols; ++c) {
      const Point2 p{c * pixel, r * pixel};
      int noise = 0;
      const Colour col =
          BaseColour(static_cast<Surface>(surfaces.at<uint8_t>(r, c)), p,
                     layout, pixel, slow_zone_tint, &noise);
      const int n = static_cast<int>(std::lround(rng.Uniform(-noise, noise)));
      out.at<cv::Vec3b>(r, c) = {
          static_cast<uint8_t>(std::clamp(col.b + n, 0, 255)),
          static_cast<uint8_t>(std::clamp(col.g + n, 0, 255)),
          static_cast<uint8_t>(std::clamp(col.r + n, 0, 255))};
    }
  }
  return out;
}

cv::Mat WalkableMask(const cv::Mat& surfaces) {
  return MapSurfaces(
      surfaces, [](Surface s) { return !IsObstacle(s); }, 1);
}

cv::Mat ObstacleMask(const cv::Mat& surfaces) {
  return MapSurfaces(
      surfaces, [](Surface s) { return IsObstacle(s); }, 255);
}

}  // namespace dcm::synth
