#include "synth/layout.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dcm::synth {
namespace {

// The design is drawn on a 16 m x 12 m ground (see the header's sketch).
constexpr double kDesignWidth = 16.0;
constexpr double kDesignHeight = 12.0;
// Obstacles touching the border extend this far beyond it, so nobody can
// walk around them outside the ground.
constexpr double kBeyond = 5.0;

// Scales design coordinates to the requested ground.
struct Scaler {
  double sx, sy;
  Point2 P(double x, double y) const { return {x * sx, y * sy}; }
  Box B(double x0, double y0, double x1, double y1) const {
    return {x0 * sx, y0 * sy, x1 * sx, y1 * sy};
  }
};

// Distance from `p` to box `b` (0 inside) and the unit vector away from it.
double BoxDistance(const Box& b, Point2 p, Point2* away) {
  const double dx = std::max({b.x0 - p.x, 0.0, p.x - b.x1});
  const double dy = std::max({b.y0 - p.y, 0.0, p.y - b.y1});
  const double d = std::hypot(dx, dy);
  if (d > 0) {
    *away = {(p.x < b.x0 ? -dx : dx) / d, (p.y < b.y0 ? -dy : dy) / d};
    return d;
  }
  // Inside: push out through the nearest side.
  const double left = p.x - b.x0, right = b.x1 - p.x, top = p.y - b.y0,
               bottom = b.y1 - p.y;
  const double m = std::min({left, right, top, bottom});
  if (m == left) {
    *away = {-1, 0};
  } else if (m == right) {
    *away = {1, 0};
  } else if (m == top) {
    *away = {0, -1};
  } else {
    *away = {0, 1};
  }
  return 0;
}

}  // namespace

Layout Layout::Make(double width_m, double height_m,
                    const Behaviours& behaviours) {
  const Scaler s{width_m / kDesignWidth, height_m / kDesignHeight};
  const double far_x = kDesignWidth + kBeyond, far_y = kDesignHeight + kBeyond;
  Layout l;
  l.width_m_ = width_m;
  l.height_m_ = height_m;

  // Building along the top with a doorway recess at x in [10.0, 11.2].
  l.obstacles_ = {
      {s.B(-kBeyond, -kBeyond, 10.0, 2.4), Surface::kBuilding},
      {s.B(11.2, -kBeyond, far_x, 2.4), Surface::kBuilding},
      {s.B(10.0, -kBeyond, 11.2, 1.2), Surface::kBuilding},
      // Walls on either side of the corridor.
      {s.B(-kBeyond, 5.0, 0.8, far_y), Surface::kWall},
      {s.B(2.4, 5.0, 3.6, far_y), Surface::kWall},
      // Hedge row between pavement and plaza, with two gaps.
      {s.B(3.6, 5.0, 4.2, 6.0), Surface::kHedge},
      {s.B(5.8, 5.0, 11.6, 6.0), Surface::kHedge},
      {s.B(13.4, 5.0, far_x, 6.0), Surface::kHedge},
  };
  l.doorway_ = s.B(10.0, 1.2, 11.2, 2.4);
  l.pavement_ = s.B(0.0, 2.4, kDesignWidth, 5.0);
  l.slow_zone_ = s.B(6.4, 2.4, 8.8, 5.0);
  l.shop_window_ = s.B(6.4, 2.0, 8.8, 2.4);
  l.corridor_ = s.B(0.8, 5.0, 2.4, kDesignHeight);
  l.plaza_ = s.B(3.6, 6.0, kDesignWidth, kDesignHeight);
  l.kiosk_centre_ = s.P(9.4, 9.0);
  l.kiosk_radius_ = 1.0 * std::min(s.sx, s.sy);

  auto add = [&](const char* name, double x, double y, double hx, double hy,
                 double ox = 0, double oy = 0) {
    l.nodes_.push_back({name, s.P(x, y), s.P(hx, hy), {ox, oy}});
    return static_cast<int>(l.nodes_.size()) - 1;
  };
  const int pl = add("pavement_left", 0.0, 3.7, 0.0, 0.7, -1, 0);
  const int pc = add("corridor_mouth", 1.6, 3.7, 0.3, 0.6);
  const int pg2 = add("pavement_gap2", 5.0, 3.7, 0.3, 0.6);
  const int pd = add("door_front", 10.6, 3.7, 0.15, 0.6);
  const int pg = add("pavement_gap", 12.5, 3.7, 0.3, 0.6);
  const int pr = add("pavement_right", kDesignWidth, 3.7, 0.0, 0.7, 1, 0);
  const int door = add("door", 10.6, 1.5, 0.2, 0.05);
  const int cb = add("corridor_bottom", 1.6, kDesignHeight, 0.35, 0.0, 0, 1);
  const int ct = add("corridor_top", 1.6, 5.3, 0.3, 0.1);
  const int g2 = add("gap2", 5.0, 5.5, 0.3, 0.1);
  const int g2in = add("gap2_plaza", 5.0, 6.6, 0.3, 0.2);
  const int g = add("gap", 12.5, 5.5, 0.35, 0.1);
  const int gin = add("gap_plaza", 12.5, 6.6, 0.35, 0.2);
  const int ksw = add("kiosk_south_west", 8.2, 10.8, 0.3, 0.3);
  const int kse = add("kiosk_south_east", 10.6, 10.8, 0.3, 0.3);
  const int zr = add("plaza_right", kDesignWidth, 9.0, 0.0, 2.0, 1, 0);
  const int zbl = add("plaza_bottom_left", 5.8, kDesignHeight, 1.4, 0.0, 0, 1);
  const int zbr =
      add("plaza_bottom_right", 13.6, kDesignHeight, 1.6, 0.0, 0, 1);
  l.door_node_ = door;
  l.door_front_node_ = pd;

  l.out_edges_.assign(l.nodes_.size(), {});
  auto one_way = [&](int a, int b) { l.out_edges_[a].push_back(b); };
  auto two_way = [&](int a, int b) {
    one_way(a, b);
    one_way(b, a);
  };
  const std::pair<int, int> walkways[] = {
      {pl, pc},    {pc, pg2}, {pg2, pd},  {pd, pg},  {pg, pr},
      {pd, door},  {pg2, g2}, {g2, g2in}, {pg, g},   {g, gin},
      {g2in, zbl}, {gin, zr}, {gin, zbr}, {zr, zbr},
  };
  for (auto [a, b] : walkways) two_way(a, b);
  // West and east halves of the plaza meet only around the kiosk.
  for (int west : {g2in, zbl}) two_way(west, ksw);
  for (int east : {gin, zr, zbr}) two_way(kse, east);
  two_way(ksw, kse);
  if (!behaviours.kiosk_south) {
    const int knw = add("kiosk_north_west", 8.2, 7.2, 0.3, 0.3);
    const int kne = add("kiosk_north_east", 10.6, 7.2, 0.3, 0.3);
    l.out_edges_.resize(l.nodes_.size());
    for (int west : {g2in, zbl}) two_way(west, knw);
    for (int east : {gin, zr, zbr}) two_way(kne, east);
    two_way(knw, kne);
  }
  if (behaviours.one_way_corridor) {
    one_way(cb, ct);
    one_way(ct, pc);
  } else {
    two_way(cb, ct);
    two_way(ct, pc);
  }

  // Entrances: spawn weight, then destination weights.
  struct Row {
    int origin;
    double weight;
    std::vector<std::pair<int, double>> to;
  };
  const std::vector<Row> table = {
      {pl,
       0.20,
       {{pr, .45}, {door, .10}, {zr, .15}, {zbl, .12}, {zbr, .10}, {cb, .08}}},
      {pr,
       0.18,
       {{pl, .45}, {door, .10}, {zr, .10}, {zbl, .15}, {zbr, .12}, {cb, .08}}},
      {door,
       0.14,
       {{pl, .30}, {pr, .30}, {zr, .12}, {zbl, .12}, {zbr, .10}, {cb, .06}}},
      {cb,
       0.12,
       {{pl, .20}, {pr, .35}, {door, .25}, {zr, .10}, {zbl, .05}, {zbr, .05}}},
      {zr,
       0.14,
       {{pl, .25}, {pr, .12}, {door, .10}, {zbl, .30}, {zbr, .18}, {cb, .05}}},
      {zbl,
       0.11,
       {{pl, .20}, {pr, .15}, {door, .10}, {zr, .35}, {zbr, .15}, {cb, .05}}},
      {zbr,
       0.11,
       {{pl, .25}, {pr, .10}, {door, .10}, {zr, .20}, {zbl, .30}, {cb, .05}}},
  };
  for (const Row& row : table) {
    Origin o{row.origin, row.weight, {}};
    for (auto [to, w] : row.to) {
      if (to != row.origin && !l.Route(row.origin, to).empty())
        o.destinations.push_back({to, w});
    }
    if (!o.destinations.empty()) l.origins_.push_back(std::move(o));
  }
  return l;
}

Surface Layout::SurfaceAt(Point2 p) const {
  if (Distance(p, kiosk_centre_) <= kiosk_radius_) return Surface::kKiosk;
  for (const auto& [box, surface] : obstacles_) {
    if (box.Contains(p)) return surface;
  }
  if (doorway_.Contains(p)) return Surface::kDoorway;
  if (slow_zone_.Contains(p)) return Surface::kSlowZone;
  if (pavement_.Contains(p)) return Surface::kPavement;
  if (corridor_.Contains(p)) return Surface::kCorridor;
  return Surface::kPlaza;
}

double Layout::ObstacleDistance(Point2 p, Point2* away) const {
  const Point2 from_kiosk = p - kiosk_centre_;
  const double r = std::hypot(from_kiosk.x, from_kiosk.y);
  double best = std::max(r - kiosk_radius_, 0.0);
  *away = r > 0 ? (1.0 / r) * from_kiosk : Point2{1, 0};
  for (const auto& [box, surface] : obstacles_) {
    Point2 dir;
    const double d = BoxDistance(box, p, &dir);
    if (d < best) {
      best = d;
      *away = dir;
    }
  }
  return best;
}

bool Layout::InBounds(Point2 p) const {
  return p.x >= 0 && p.x <= width_m_ && p.y >= 0 && p.y <= height_m_;
}

int Layout::FindNode(const std::string& name) const {
  for (size_t i = 0; i < nodes_.size(); ++i) {
    if (nodes_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

std::vector<int> Layout::Route(int from, int to) const {
  // Dijkstra on a graph of ~20 nodes; ties go to the lower index.
  const size_t n = nodes_.size();
  std::vector<double> dist(n, std::numeric_limits<double>::infinity());
  std::vector<int> prev(n, -1);
  std::vector<bool> done(n, false);
  dist[from] = 0;
  for (size_t iter = 0; iter < n; ++iter) {
    int u = -1;
    for (size_t i = 0; i < n; ++i) {
      if (!done[i] && std::isfinite(dist[i]) && (u < 0 || dist[i] < dist[u]))
        u = i;
    }
    if (u < 0 || u == to) break;
    done[u] = true;
    for (int v : out_edges_[u]) {
      const double d = dist[u] + Distance(nodes_[u].centre, nodes_[v].centre);
      if (d < dist[v]) {
        dist[v] = d;
        prev[v] = u;
      }
    }
  }
  if (!std::isfinite(dist[to])) return {};
  std::vector<int> route;
  for (int v = to; v >= 0; v = prev[v]) route.push_back(v);
  std::reverse(route.begin(), route.end());
  return route;
}

}  // namespace dcm::synth
