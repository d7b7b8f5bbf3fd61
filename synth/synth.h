// Seeded generator of a synthetic pedestrian scene whose agents follow rules
// tied to places (a doorway they turn into, a one-way corridor, a slow zone,
// a kiosk passed on one side), so that only a location-specific memory can
// predict them. It writes the same on-disk formats as a real ETH/UCY scene
// (EWAP obsmat.txt, H.txt, reference/walkable/map PNGs, scenes.json).
// See docs/synthetic.md for the scene and the file contract.
//
// Example:
//   dcm::synth::Options options;
//   options.seed = 7;
//   RETURN_IF_ERROR(dcm::synth::WriteScene(options, "/tmp/synth_data"));
//
// All functions are thread-compatible and keep no global state.
#ifndef DCM_SYNTH_SYNTH_H_
#define DCM_SYNTH_SYNTH_H_

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry.h"
#include "synth/options.h"

namespace dcm::synth {

// One agent: a position in every annotated frame from its entry to its exit.
struct Track {
  // Pedestrian id in obsmat.txt, 1-based, in order of first appearance.
  int id = 0;
  // Index of the first annotated frame; its frame id is first_frame *
  // options.frame_step, and the track continues on consecutive frames.
  int first_frame = 0;
  // Image coordinates (x = column, y = row; integer values are pixel centres).
  std::vector<Point2> pixel;
  // World metres as written to obsmat.txt (x, y); pixel[i] is the image of
  // world[i] through the scene's homography.
  std::vector<Point2> world;
  // Route node names where the agent entered and where it left (for tests
  // and debugging; e.g. "pavement_left", "door", "plaza_right").
  std::string origin;
  std::string destination;

  int last_frame() const {
    return first_frame + static_cast<int>(pixel.size()) - 1;
  }
};

// An axis-aligned box in pixels.
struct PixelBox {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool Contains(Point2 p) const {
    return p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1;
  }
};

// Where the scene's rules act, in pixels.
struct Landmarks {
  PixelBox doorway;     // recess in the building wall; walkers end inside it
  PixelBox pavement;    // the band in front of the building, walked both ways
  PixelBox corridor;    // walked upwards (decreasing row) only, when one-way
  PixelBox slow_zone;   // on the pavement, in front of the shop window
  PixelBox plaza;       // the open area below the hedge row
  Point2 kiosk_centre;  // routes pass below it (larger row), when enabled
  double kiosk_radius = 0;
};

// A generated scene held in memory.
struct Scene {
  Options options;
  // Sorted by id.
  std::vector<Track> tracks;
  // reference.png: CV_8UC3, BGR, options.height x options.width.
  cv::Mat reference;
  // walkable.png: CV_8UC1, 1 walkable, 0 not.
  cv::Mat walkable;
  // map.png: CV_8UC1, 255 obstacle, 0 free.
  cv::Mat obstacles;
  // H.txt: maps homogeneous [row, col, 1] to world [x, y, 1] (EWAP order).
  Eigen::Matrix3d world_from_row_col;
  Landmarks landmarks;
};

// Returns the scene described by `options`: tracks, images and homography.
// INVALID_ARGUMENT if ValidateOptions fails. Deterministic in `options`.
absl::StatusOr<Scene> Generate(const Options& options);

// Generates the scene and writes it under `out_dir` (created if missing):
// out_dir/<name>/{obsmat.txt,H.txt,reference.png,walkable.png,map.png} and
// out_dir/scenes.json. An existing scenes.json keeps its other scenes and
// this name's entry is replaced; if it exists but is not a scenes.json,
// FAILED_PRECONDITION and nothing is written. Files are written atomically.
absl::Status WriteScene(const Options& options, const std::string& out_dir);
// As above, for a scene already generated.
absl::Status WriteScene(const Scene& scene, const std::string& out_dir);

// Counts in the ETH/UCY protocol: windows of `length` consecutive annotated
// frames in which at least one agent is present in all of them, and samples
// (one such agent in one such window).
struct WindowCounts {
  int windows = 0;
  int samples = 0;
};
WindowCounts CountWindows(const Scene& scene, int length = 18);

// Returns the reference image enlarged `scale` times with every track drawn
// over it (a dot where it starts), for looking at a scene.
cv::Mat DrawTracks(const Scene& scene, int scale = 2);

}  // namespace dcm::synth

#endif  // DCM_SYNTH_SYNTH_H_
