#include "synth/synth.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/file.h"
#include "common/rng.h"
#include "common/status.h"
#include "synth/layout.h"
#include "synth/render.h"
#include "synth/simulator.h"
#include "synth/writer.h"

namespace dcm::synth {
namespace {

// Allowed stretch of the 16 m x 12 m design per axis, and between the axes.
constexpr double kMinStretch = 0.75, kMaxStretch = 4.0, kMaxAnisotropy = 2.0;
// Mixed into the seed for the image texture, so it has its own stream.
constexpr uint64_t kTextureSeedSalt = 0x7e47u;

absl::Status Invalid(const char* field, const std::string& why) {
  return absl::InvalidArgumentError(
      absl::StrCat("synth::Options.", field, ": ", why));
}

PixelBox ToPixels(const Box& b, double ppm) {
  return {b.x0 * ppm, b.y0 * ppm, b.x1 * ppm, b.y1 * ppm};
}

absl::StatusOr<std::string> EncodePng(const cv::Mat& image) {
  try {
    std::vector<uint8_t> buffer;
    if (!cv::imencode(".png", image, buffer))
      return absl::InternalError("PNG encoding failed");
    return std::string(buffer.begin(), buffer.end());
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("PNG encoding failed: ", e.what()));
  }
}

}  // namespace

absl::Status ValidateOptions(const Options& o) {
  if (o.name.empty()) return Invalid("name", "empty");
  for (char c : o.name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') || c == '_' || c == '-';
    if (!ok)
      return Invalid("name",
                     absl::StrCat("'", o.name,
                                  "' has characters other than [A-Za-z0-9_-]"));
  }
  if (!(o.pixels_per_metre > 0))
    return Invalid("pixels_per_metre", "must be positive");
  const double w = (o.width - 1) / o.pixels_per_metre,
               h = (o.height - 1) / o.pixels_per_metre;
  const double sx = w / 16.0, sy = h / 12.0;
  if (sx < kMinStretch || sy < kMinStretch || sx > kMaxStretch ||
      sy > kMaxStretch || sx > kMaxAnisotropy * sy ||
      sy > kMaxAnisotropy * sx) {
    return Invalid(
        "width/height",
        absl::StrCat(
            "ground is ", w, " m x ", h,
            " m; the 16 m x 12 m design can be "
            "stretched by 0.75 to 4 per axis, by at most 2x more on one axis"));
  }
  if (o.num_frames <= 0) return Invalid("num_frames", "must be positive");
  if (o.warmup_frames < 0) return Invalid("warmup_frames", "must be >= 0");
  if (o.frame_step <= 0) return Invalid("frame_step", "must be positive");
  if (!(o.seconds_per_step > 0 && o.seconds_per_step <= 2)) {
    return Invalid("seconds_per_step", "must be in (0, 2]");
  }
  if (!(o.spawn_rate >= 0 && o.spawn_rate <= 2))
    return Invalid("spawn_rate", "must be in [0, 2]");
  if (!(o.mean_speed >= 0.6 && o.mean_speed <= 2.0)) {
    return Invalid("mean_speed", "must be in [0.6, 2] m/s");
  }
  if (!(o.speed_stddev >= 0 && o.speed_stddev <= 0.5)) {
    return Invalid("speed_stddev", "must be in [0, 0.5]");
  }
  if (!(o.position_noise >= 0 && o.position_noise <= 0.1)) {
    return Invalid("position_noise", "must be in [0, 0.1] m");
  }
  if (o.slow_zone_tint < 0 || o.slow_zone_tint > 80) {
    return Invalid("slow_zone_tint", "must be in [0, 80]");
  }
  const Behaviours& b = o.behaviours;
  if (!(b.door_turn_probability >= 0 && b.door_turn_probability <= 1)) {
    return Invalid("behaviours.door_turn_probability", "must be in [0, 1]");
  }
  if (!(b.slow_factor >= 0.1 && b.slow_factor <= 1)) {
    return Invalid("behaviours.slow_factor", "must be in [0.1, 1]");
  }
  return absl::OkStatus();
}

absl::StatusOr<Scene> Generate(const Options& options) {
  RETURN_IF_ERROR(ValidateOptions(options));
  const double ppm = options.pixels_per_metre;
  // The ground spans the pixel centres, from pixel 0 to pixel width - 1.
  const Layout layout =
      Layout::Make((options.width - 1) / ppm, (options.height - 1) / ppm,
                   options.behaviours);

  Scene scene;
  scene.options = options;
  // World metres: x to the right, y up, origin at pixel (width/2, height/2).
  // Entries are rounded as H.txt prints them, so the file is exact.
  const double x0 = -0.5 * options.width / ppm, y0 = 0.5 * options.height / ppm;
  scene.world_from_row_col << 0, 1 / ppm, x0, -1 / ppm, 0, y0, 0, 0, 1;
  scene.world_from_row_col =
      scene.world_from_row_col.unaryExpr(&RoundAsPrinted);
  const auto& m = scene.world_from_row_col;

  Rng rng(options.seed);
  std::vector<SimTrack> sim = Simulate(options, layout, rng);
  scene.tracks.reserve(sim.size());
  for (size_t i = 0; i < sim.size(); ++i) {
    Track t;
    t.id = static_cast<int>(i) + 1;
    t.first_frame = sim[i].first_frame;
    t.origin = layout.nodes()[sim[i].origin].name;
    t.destination = layout.nodes()[sim[i].destination].name;
    for (Point2 p : sim[i].positions) {
      // Scene metres -> world, rounded as printed; the pixel is its exact
      // image through the (printed) homography.
      const Point2 w{RoundAsPrinted(x0 + p.x), RoundAsPrinted(y0 - p.y)};
      t.world.push_back(w);
      t.pixel.push_back({(w.x - m(0, 2)) / m(0, 1), (w.y - m(1, 2)) / m(1, 0)});
    }
    scene.tracks.push_back(std::move(t));
  }

  const cv::Mat surfaces =
      RasterizeSurfaces(layout, options.width, options.height, ppm);
  scene.reference =
      RenderReference(surfaces, layout, ppm, options.slow_zone_tint,
                      options.seed ^ kTextureSeedSalt);
  scene.walkable = WalkableMask(surfaces);
  scene.obstacles = ObstacleMask(surfaces);
  scene.landmarks = {
      ToPixels(layout.doorway(), ppm),  ToPixels(layout.pavement(), ppm),
      ToPixels(layout.corridor(), ppm), ToPixels(layout.slow_zone(), ppm),
      ToPixels(layout.plaza(), ppm),    ppm * layout.kiosk_centre(),
      ppm * layout.kiosk_radius()};
  return scene;
}

absl::Status WriteScene(const Options& options, const std::string& out_dir) {
  ASSIGN_OR_RETURN(const Scene scene, Generate(options));
  return WriteScene(scene, out_dir);
}

absl::Status WriteScene(const Scene& scene, const std::string& out_dir) {
  RETURN_IF_ERROR(ValidateOptions(scene.options));
  const std::string json_path = out_dir + "/scenes.json";
  std::optional<std::string> existing;
  if (std::filesystem::exists(json_path)) {
    ASSIGN_OR_RETURN(existing, ReadFileToString(json_path));
  }
  ASSIGN_OR_RETURN(const std::string json, MergeScenesJson(existing, scene));
  ASSIGN_OR_RETURN(const std::string reference, EncodePng(scene.reference));
  ASSIGN_OR_RETURN(const std::string walkable, EncodePng(scene.walkable));
  ASSIGN_OR_RETURN(const std::string obstacles, EncodePng(scene.obstacles));

  const std::string dir = out_dir + "/" + scene.options.name;
  RETURN_IF_ERROR(MakeDirectories(dir));
  RETURN_IF_ERROR(
      WriteFileAtomically(dir + "/obsmat.txt", FormatObsmat(scene)));
  RETURN_IF_ERROR(WriteFileAtomically(dir + "/H.txt", FormatHomography(scene)));
  RETURN_IF_ERROR(WriteFileAtomically(dir + "/reference.png", reference));
  RETURN_IF_ERROR(WriteFileAtomically(dir + "/walkable.png", walkable));
  RETURN_IF_ERROR(WriteFileAtomically(dir + "/map.png", obstacles));
  // Last, so a reader never finds the scene listed before its files exist.
  return WriteFileAtomically(json_path, json);
}

WindowCounts CountWindows(const Scene& scene, int length) {
  const int starts = scene.options.num_frames - length + 1;
  if (length <= 0 || starts <= 0) return {};
  // present[s] = agents covering the window starting at frame s.
  std::vector<int> delta(starts + 1, 0);
  for (const Track& t : scene.tracks) {
    const int first = t.first_frame, last = t.last_frame() - length + 1;
    if (last < first) continue;
    ++delta[first];
    --delta[last + 1];
  }
  WindowCounts counts;
  int present = 0;
  for (int s = 0; s < starts; ++s) {
    present += delta[s];
    counts.samples += present;
    if (present > 0) ++counts.windows;
  }
  return counts;
}

cv::Mat DrawTracks(const Scene& scene, int scale) {
  scale = std::max(scale, 1);
  cv::Mat out;
  cv::resize(scene.reference, out, {}, scale, scale, cv::INTER_NEAREST);
  static const cv::Scalar kPalette[] = {
      {0, 0, 255},   {0, 200, 0},   {255, 0, 0},   {0, 220, 255},
      {255, 0, 255}, {255, 255, 0}, {0, 128, 255}, {128, 0, 128}};
  for (const Track& t : scene.tracks) {
    std::vector<cv::Point> line;
    for (Point2 p : t.pixel) {
      line.emplace_back(static_cast<int>(std::lround(p.x * scale)),
                        static_cast<int>(std::lround(p.y * scale)));
    }
    const cv::Scalar& colour = kPalette[t.id % 8];
    cv::polylines(out, line, /*isClosed=*/false, colour, 1, cv::LINE_AA);
    cv::circle(out, line.front(), 2, colour, cv::FILLED);
  }
  return out;
}

}  // namespace dcm::synth
