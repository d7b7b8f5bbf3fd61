// Geometry and route graph of the synthetic scene (internal to dcm::synth).
//
// Coordinates are "scene metres": x = column / pixels_per_metre, y = row /
// pixels_per_metre (y points down the image; integer pixel coordinates are
// pixel centres). The design is drawn for a 16 m x 12 m ground and stretched
// per axis to the requested extent:
//
//   building   y in [0, 2.4]; doorway recess x in [10.0, 11.2], y in
//   [1.2, 2.4];
//              shop window (drawn only) along its edge at x in [6.4, 8.8]
//   pavement   y in [2.4, 5.0], full width; slow zone at x in [6.4, 8.8]
//   corridor   x in [0.8, 2.4], y in [5.0, 12], walls at x < 0.8 and x in
//   [2.4, 3.6] hedge row  y in [5.0, 6.0], x > 3.6, gaps at x in [4.2, 5.8] and
//   [11.6, 13.4] plaza      x in [3.6, 16], y in [6, 12]; kiosk of radius 1 m
//   at (9.4, 9.0)
//
//   +-------------------------------------[door]------+
//   |   building           [shop window]              |
//   +-------------------------------------+    +------+
//   | pavement             [slow zone]                |
//   |##+--+###|gap2|##########hedge#########|gap|#####|
//   |##|^ |###|                                       |
//   |##|^ |###|      plaza           (kiosk)          |
//   +--+--+---+---------------------------------------+
//     corridor

#ifndef DCM_SYNTH_LAYOUT_H_
#define DCM_SYNTH_LAYOUT_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "common/geometry.h"
#include "synth/options.h"

namespace dcm::synth {

// An axis-aligned box [x0, x1] x [y0, y1].
struct Box {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;

  bool Contains(Point2 p) const {
    return p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1;
  }
  Point2 Centre() const { return {(x0 + x1) / 2, (y0 + y1) / 2}; }
};

// What the ground is made of at a point. The first five are walkable.
enum class Surface : uint8_t {
  kPlaza = 0,
  kPavement,
  kSlowZone,  // pavement, tinted faintly in the reference image
  kCorridor,
  kDoorway,
  kBuilding,
  kWall,
  kHedge,
  kKiosk,
};

// Returns true for surfaces agents cannot enter.
inline bool IsObstacle(Surface s) { return s >= Surface::kBuilding; }

// A node of the route graph. An agent aims at centre + lane * half_extent,
// where lane is its own offset in [-1, 1]^2, so agents use parallel lanes.
struct Node {
  std::string name;
  Point2 centre;
  Point2 half_extent;
  // Non-zero for nodes on the image border: the direction out of the scene.
  Point2 outward;
};

// An entrance with its spawn weight and the weights of its destinations.
struct Origin {
  int node = -1;
  double weight = 0;
  std::vector<std::pair<int, double>> destinations;
};

// The scene's ground, obstacles, route graph and entrances.
// Immutable after Make(); thread-safe.
class Layout {
 public:
  // Returns the layout for a ground of width_m x height_m (both positive).
  static Layout Make(double width_m, double height_m,
                     const Behaviours& behaviours);

  double width_m() const { return width_m_; }
  double height_m() const { return height_m_; }

  // Returns the surface at `p`; points outside the ground are kPlaza.
  Surface SurfaceAt(Point2 p) const;
  // Returns the distance from `p` to the nearest obstacle (0 inside one) and
  // writes the unit vector pointing away from it to `*away`.
  double ObstacleDistance(Point2 p, Point2* away) const;
  // Returns true if `p` is inside the ground.
  bool InBounds(Point2 p) const;

  const std::vector<Node>& nodes() const { return nodes_; }
  const std::vector<Origin>& origins() const { return origins_; }
  // Returns the node index of `name`, or -1.
  int FindNode(const std::string& name) const;
  // Returns the shortest route (node indices, from first) along the directed
  // edges, or an empty vector if `to` cannot be reached.
  std::vector<int> Route(int from, int to) const;

  // Named areas (for rules, rendering and tests).
  const Box& doorway() const { return doorway_; }
  const Box& pavement() const { return pavement_; }
  const Box& corridor() const { return corridor_; }
  const Box& slow_zone() const { return slow_zone_; }
  const Box& plaza() const { return plaza_; }
  const Box& shop_window() const { return shop_window_; }
  Point2 kiosk_centre() const { return kiosk_centre_; }
  double kiosk_radius() const { return kiosk_radius_; }
  // Node indices of the door and of the pavement point in front of it.
  int door_node() const { return door_node_; }
  int door_front_node() const { return door_front_node_; }

 private:
  Layout() = default;

  double width_m_ = 0, height_m_ = 0;
  std::vector<std::pair<Box, Surface>> obstacles_;
  Box doorway_, pavement_, corridor_, slow_zone_, plaza_, shop_window_;
  Point2 kiosk_centre_;
  double kiosk_radius_ = 0;
  std::vector<Node> nodes_;
  std::vector<std::vector<int>> out_edges_;
  std::vector<Origin> origins_;
  int door_node_ = -1, door_front_node_ = -1;
};

}  // namespace dcm::synth

#endif  // DCM_SYNTH_LAYOUT_H_
