// Readers for the three real annotation formats of ETH/UCY. Each refuses a
// malformed file with INVALID_ARGUMENT "file:line: what is wrong"; nothing is
// skipped silently. Conventions: ../shared/data/ethucy/README.md and
// docs/data.md.
#ifndef DCM_TRAINER_READERS_H_
#define DCM_TRAINER_READERS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry.h"

namespace dcm::trainer {

// One annotated position of one agent at one frame, in the file's own units.
struct Record {
  int64_t frame = 0;
  int64_t agent = 0;
  Point2 position;
};

// Reads an EWAP obsmat.txt (8 columns: frame ped x z y vx vz vy; metres).
// Returns (frame, ped, (x, y)) in file order. Frame and ped must be integral;
// a repeated (frame, ped) pair is an error.
absl::StatusOr<std::vector<Record>> ReadEwapObsmat(const std::string& path);

// Reads a Social GAN text file (4 columns: frame ped x y; metres; tabs or
// spaces). Same checks as ReadEwapObsmat.
absl::StatusOr<std::vector<Record>> ReadSganText(const std::string& path);

// A UCY .vsp file: splines of control points plus the optional obstacle
// trailer (students003.vsp has one). Coordinates as in the file: pixels with
// the origin at the image centre and y up.
struct VspFile {
  struct ControlPoint {
    double x = 0, y = 0;
    int64_t frame = 0;  // Video frame (25 fps).
    double gaze = 0;
  };
  struct LineObstacle {
    Point2 a, b;
    int type = 0;
  };
  struct CylinderObstacle {
    Point2 center;
    double radius = 0;
    int type = 0;
    int id = 0;
    int64_t start_frame = 0, end_frame = 0;
  };
  std::vector<std::vector<ControlPoint>> splines;
  std::vector<LineObstacle> line_obstacles;
  std::vector<CylinderObstacle> cylinder_obstacles;
};

// Reads a .vsp file. Control-point frames must increase strictly within a
// spline; text after the numbers on a line is a comment.
absl::StatusOr<VspFile> ReadVsp(const std::string& path);

// Samples every spline linearly at the video frames that are multiples of
// `frame_step` inside its first and last control point, and converts to image
// pixels: column = x + origin_col, row = origin_row - y. Agent ids are the
// 1-based spline indices. Records are ordered by agent, then frame.
std::vector<Record> SampleVsp(const VspFile& vsp, int frame_step,
                              double origin_col, double origin_row);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_READERS_H_
