#include "synth/simulator.h"

#include <algorithm>
#include <cmath>

namespace dcm::synth {
namespace {

// Integration substeps per annotated frame.
constexpr int kSubsteps = 4;
// Time (s) over which the velocity relaxes to the desired one.
constexpr double kRelaxTime = 0.4;
// An agent heads for its next node once within this distance (m) of the
// current one, or once past it.
constexpr double kSwitchRadius = 0.6;
// An agent whose last node is inside the scene (the door) leaves when this
// close (m) to it.
constexpr double kArriveRadius = 0.3;
// Border exits aim this far (m) beyond the border.
constexpr double kExitOvershoot = 1.0;
// Social force: strength (m/s^2), decay length (m), agent radius (m), range
// (m) and the weight of agents behind (1 = isotropic).
constexpr double kSocialStrength = 2.0;
constexpr double kSocialDecay = 0.35;
constexpr double kAgentRadius = 0.25;
constexpr double kSocialRange = 3.0;
constexpr double kSocialBehindWeight = 0.35;
// Obstacle repulsion: strength (m/s^2), decay (m), range (m), and the
// clearance (m) an agent's centre always keeps from obstacles.
constexpr double kWallStrength = 4.0;
constexpr double kWallDecay = 0.15;
constexpr double kWallRange = 0.8;
constexpr double kWallClearance = 0.12;
// Standard deviation (m/s^2) of the random acceleration per substep.
constexpr double kAccelNoise = 0.3;
// No agent enters within this distance (m) of another.
constexpr double kSpawnClearance = 0.8;
// Agents still in the scene after this many frames are removed (stuck).
constexpr int kMaxAgeFrames = 400;

double Norm(Point2 p) { return std::hypot(p.x, p.y); }
double Dot(Point2 a, Point2 b) { return a.x * b.x + a.y * b.y; }
Point2 Unit(Point2 p) {
  const double n = Norm(p);
  return n > 1e-9 ? (1.0 / n) * p : Point2{0, 0};
}

struct Agent {
  Point2 pos, vel;
  double preferred_speed = 0;
  Point2 lane;                  // per-agent offset in [-1, 1]^2
  std::vector<int> route;       // node indices; route[0] is the origin
  std::vector<Point2> targets;  // targets[0] = entry point; one per node
  size_t next = 1;              // index of the node being walked to
  bool door_decided = false;    // the doorway rule has been applied
  bool done = false;
  int age = 0;
  int track = -1;  // index into the output, once annotated
};

class Simulator {
 public:
  Simulator(const Options& options, const Layout& layout, Rng& rng)
      : options_(options), b_(options.behaviours), layout_(layout), rng_(rng) {
    for (const Origin& o : layout_.origins()) total_weight_ += o.weight;
  }

  std::vector<SimTrack> Run() {
    const int frames = options_.warmup_frames + options_.num_frames;
    for (int f = 0; f < frames; ++f) {
      Spawn();
      if (f >= options_.warmup_frames) Record(f - options_.warmup_frames);
      for (int s = 0; s < kSubsteps; ++s)
        Step(options_.seconds_per_step / kSubsteps);
      RemoveFinished();
    }
    return std::move(tracks_);
  }

 private:
  // Returns the point agent `a` aims at for route node `k`.
  Point2 Target(const Agent& a, size_t k) {
    const Node& n = layout_.nodes()[a.route[k]];
    const Point2 u{rng_.Uniform(-1, 1), rng_.Uniform(-1, 1)};
    const Point2 off = 0.75 * a.lane + 0.25 * u;
    Point2 t{n.centre.x + off.x * n.half_extent.x,
             n.centre.y + off.y * n.half_extent.y};
    if (k + 1 == a.route.size()) t = t + kExitOvershoot * n.outward;
    return t;
  }

  // Each entrance spawns an agent with probability spawn_rate * its share of
  // the weight. If the scene is still empty, one entrance (picked by weight)
  // spawns anyway, so that every annotated frame has somebody in it.
  void Spawn() {
    for (const Origin& o : layout_.origins()) {
      if (rng_.Bernoulli(
              std::min(1.0, options_.spawn_rate * o.weight / total_weight_))) {
        SpawnAt(o);
      }
    }
    if (agents_.empty() && options_.spawn_rate > 0) {
      double pick = rng_.Uniform(0, total_weight_);
      for (const Origin& o : layout_.origins()) {
        if (pick < o.weight || &o == &layout_.origins().back()) {
          SpawnAt(o);
          break;
        }
        pick -= o.weight;
      }
    }
  }

  // Adds an agent entering at `o`, unless someone stands too close.
  void SpawnAt(const Origin& o) {
    double total = 0;
    for (const auto& d : o.destinations) total += d.second;
    double pick = rng_.Uniform(0, total);
    int dest = o.destinations.back().first;
    for (const auto& [node, w] : o.destinations) {
      if (pick < w) {
        dest = node;
        break;
      }
      pick -= w;
    }
    Agent a;
    a.route = layout_.Route(o.node, dest);
    a.lane = {rng_.Uniform(-1, 1), rng_.Uniform(-1, 1)};
    a.preferred_speed = std::clamp(
        rng_.Normal(options_.mean_speed, options_.speed_stddev), 0.6, 2.0);
    const Node& n = layout_.nodes()[o.node];
    a.pos = Point2{n.centre.x + a.lane.x * n.half_extent.x,
                   n.centre.y + a.lane.y * n.half_extent.y} -
            0.05 * n.outward;
    a.targets.push_back(a.pos);
    for (size_t k = 1; k < a.route.size(); ++k)
      a.targets.push_back(Target(a, k));
    a.vel = a.preferred_speed * Unit(a.targets[1] - a.pos);
    const bool crowded =
        std::any_of(agents_.begin(), agents_.end(), [&](const Agent& other) {
          return Distance(other.pos, a.pos) < kSpawnClearance;
        });
    if (!crowded) agents_.push_back(std::move(a));
  }

  void Record(int frame) {
    for (Agent& a : agents_) {
      if (a.track < 0) {
        a.track = static_cast<int>(tracks_.size());
        tracks_.push_back({frame, {}, a.route.front(), a.route.back()});
      }
      Point2 p{a.pos.x + rng_.Normal(0, options_.position_noise),
               a.pos.y + rng_.Normal(0, options_.position_noise)};
      p.x = std::clamp(p.x, 0.0, layout_.width_m());
      p.y = std::clamp(p.y, 0.0, layout_.height_m());
      SimTrack& t = tracks_[a.track];
      t.positions.push_back(p);
      t.destination = a.route.back();
    }
  }

  // Returns the acceleration of agents_[i] from the current state.
  Point2 Acceleration(size_t i) {
    const Agent& a = agents_[i];
    const Point2 to_target = Unit(a.targets[a.next] - a.pos);
    double speed = a.preferred_speed;
    if (b_.slow_zone && layout_.slow_zone().Contains(a.pos))
      speed *= b_.slow_factor;
    Point2 acc = (1.0 / kRelaxTime) * (speed * to_target - a.vel);
    if (b_.social) {
      const Point2 heading = Norm(a.vel) > 0.1 ? Unit(a.vel) : to_target;
      for (size_t j = 0; j < agents_.size(); ++j) {
        if (j == i) continue;
        const Point2 d = a.pos - agents_[j].pos;
        const double r = Norm(d);
        if (r >= kSocialRange || r < 1e-9) continue;
        const Point2 n = (1.0 / r) * d;
        const double cos_phi = -Dot(n, heading);
        const double w =
            kSocialBehindWeight + (1 - kSocialBehindWeight) * (1 + cos_phi) / 2;
        acc = acc + (w * kSocialStrength *
                     std::exp((2 * kAgentRadius - r) / kSocialDecay)) *
                        n;
      }
    }
    Point2 away;
    const double wall = layout_.ObstacleDistance(a.pos, &away);
    if (wall < kWallRange) {
      acc =
          acc +
          (kWallStrength * std::exp((kAgentRadius - wall) / kWallDecay)) * away;
    }
    return acc +
           Point2{rng_.Normal(0, kAccelNoise), rng_.Normal(0, kAccelNoise)};
  }

  bool Clear(Point2 p) const {
    Point2 away;
    return layout_.ObstacleDistance(p, &away) >= kWallClearance;
  }

  void Step(double dt) {
    std::vector<Point2> acc(agents_.size());
    for (size_t i = 0; i < agents_.size(); ++i) acc[i] = Acceleration(i);
    for (size_t i = 0; i < agents_.size(); ++i) {
      Agent& a = agents_[i];
      a.vel = a.vel + dt * acc[i];
      const double max_speed = 1.3 * a.preferred_speed;
      if (Norm(a.vel) > max_speed) a.vel = max_speed * Unit(a.vel);
      const Point2 moved = a.pos + dt * a.vel;
      if (Clear(moved)) {
        a.pos = moved;
      } else if (Clear({moved.x, a.pos.y})) {  // slide along the obstacle
        a.pos.x = moved.x;
        a.vel.y = 0;
      } else if (Clear({a.pos.x, moved.y})) {
        a.pos.y = moved.y;
        a.vel.x = 0;
      } else {
        a.vel = {0, 0};
      }
      AdvanceRoute(a);
    }
  }

  // Moves on to the next node once the current one is reached, applying the
  // doorway rule at the door front.
  void AdvanceRoute(Agent& a) {
    while (!a.done) {
      const Point2 rel = a.pos - a.targets[a.next];
      const bool past = Dot(rel, a.targets[a.next] - a.targets[a.next - 1]) > 0;
      if (a.next + 1 == a.route.size()) {
        a.done = Norm(rel) < kArriveRadius || past;
        return;
      }
      if (Norm(rel) >= kSwitchRadius && !past) return;
      const int here = a.route[a.next];
      const int door = layout_.door_node();
      if (b_.doorway && !a.door_decided && here == layout_.door_front_node() &&
          a.route[a.next - 1] != door && a.route[a.next + 1] != door) {
        a.door_decided = true;
        if (rng_.Bernoulli(b_.door_turn_probability)) {
          a.route.resize(a.next + 1);
          a.targets.resize(a.next + 1);
          a.route.push_back(door);
          a.targets.push_back(Target(a, a.next + 1));
        }
      }
      ++a.next;
    }
  }

  void RemoveFinished() {
    std::vector<Agent> kept;
    kept.reserve(agents_.size());
    for (Agent& a : agents_) {
      ++a.age;
      if (!a.done && layout_.InBounds(a.pos) && a.age < kMaxAgeFrames)
        kept.push_back(std::move(a));
    }
    agents_ = std::move(kept);
  }

  const Options& options_;
  const Behaviours& b_;
  const Layout& layout_;
  Rng& rng_;
  double total_weight_ = 0;
  std::vector<Agent> agents_;
  std::vector<SimTrack> tracks_;
};

}  // namespace

std::vector<SimTrack> Simulate(const Options& options, const Layout& layout,
                               Rng& rng) {
  return Simulator(options, layout, rng).Run();
}

}  // namespace dcm::synth
