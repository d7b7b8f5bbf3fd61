#include "server/validation.h"

#include <Eigen/Core>
#include <optional>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/homography.h"

namespace dcm::server {
namespace {

absl::StatusOr<Homography> SceneHomography(const serving::SceneInfo& scene) {
  if (!scene.world_from_pixel.has_value()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "units: UNITS_METERS needs a homography, and scene '", scene.name,
        "' has none; send pixels (UNITS_PIXELS)"));
  }
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = (*scene.world_from_pixel)[r * 3 + c];
  return Homography::FromWorldFromPixel(m, PixelOrder::kColRow);
}

}  // namespace

absl::StatusOr<int> ValidateNumSamples(int num_samples,
                                       const RequestLimits& limits) {
  if (num_samples == 0) return 1;
  if (num_samples < 0 || num_samples > limits.max_samples) {
    return absl::InvalidArgumentError(
        absl::StrCat("num_samples: ", num_samples, " is out of range 1..",
                     limits.max_samples, " (0 means 1)"));
  }
  return num_samples;
}

absl::StatusOr<int> ValidateWalkableCandidates(int walkable_candidates,
                                               const RequestLimits& limits) {
  if (walkable_candidates < 0 ||
      walkable_candidates > limits.max_candidates) {
    return absl::InvalidArgumentError(absl::StrCat(
        "walkable_candidates: ", walkable_candidates, " is out of range 0..",
        limits.max_candidates, " (0 = no selection)"));
  }
  return walkable_candidates;
}

absl::StatusOr<bool> IsMeters(int units) {
  switch (units) {
    case dcm::v1::UNITS_UNSPECIFIED:
    case dcm::v1::UNITS_PIXELS:
      return false;
    case dcm::v1::UNITS_METERS:
      return true;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("units: unknown value ", units));
  }
}

absl::StatusOr<std::vector<std::vector<Point2>>> ValidateTracks(
    const google::protobuf::RepeatedPtrField<dcm::v1::AgentTrack>& agents,
    bool meters, int obs_len, const serving::SceneInfo* scene,
    const RequestLimits& limits) {
  if (agents.empty())
    return absl::InvalidArgumentError("agents: at least one agent is required");
  if (agents.size() > limits.max_agents) {
    return absl::InvalidArgumentError(
        absl::StrCat("agents: ", agents.size(), " agents, at most ",
                     limits.max_agents, " per request"));
  }
  std::optional<Homography> homography;
  if (meters && scene != nullptr) {
    absl::StatusOr<Homography> h = SceneHomography(*scene);
    if (!h.ok()) return h.status();
    homography = *h;
  }
  std::unordered_map<std::string, int> seen;
  std::vector<std::vector<Point2>> tracks;
  tracks.reserve(agents.size());
  for (int i = 0; i < agents.size(); ++i) {
    const dcm::v1::AgentTrack& agent = agents[i];
    if (agent.id().empty())
      return absl::InvalidArgumentError(
          absl::StrCat("agents[", i, "].id: empty"));
    auto [it, inserted] = seen.emplace(agent.id(), i);
    if (!inserted) {
      return absl::InvalidArgumentError(
          absl::StrCat("agents[", i, "].id: '", agent.id(),
                       "' duplicates agents[", it->second, "].id"));
    }
    if (agent.observed_size() != obs_len) {
      return absl::InvalidArgumentError(
          absl::StrCat("agents[", i, "].observed: expected ", obs_len,
                       " points, got ", agent.observed_size()));
    }
    std::vector<Point2> track;
    track.reserve(obs_len);
    for (int t = 0; t < obs_len; ++t) {
      const Point2 p{agent.observed(t).x(), agent.observed(t).y()};
      if (!IsFinite(p)) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "agents[%d].observed[%d]: coordinates must be finite, got (%g, %g)",
            i, t, p.x, p.y));
      }
      const Point2 px = homography ? homography->WorldToPixel(p) : p;
      if (scene != nullptr) {
        const double w = static_cast<double>(scene->width);
        const double h = static_cast<double>(scene->height);
        const double m = limits.outside_margin;
        if (!IsFinite(px) || px.x < -m * w || px.x > (1 + m) * w ||
            px.y < -m * h || px.y > (1 + m) * h) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "agents[%d].observed[%d]: (%g, %g)%s is far outside scene '%s' "
              "(%dx%d pixels; allowed x in [%g, %g], y in [%g, %g] px)",
              i, t, p.x, p.y,
              meters ? absl::StrFormat(" m = (%g, %g) px", px.x, px.y) : "",
              scene->name, static_cast<int>(scene->width),
              static_cast<int>(scene->height), -m * w, (1 + m) * w, -m * h,
              (1 + m) * h));
        }
      }
      track.push_back(px);
    }
    tracks.push_back(std::move(track));
  }
  return tracks;
}

Point2 PixelsToUnits(const serving::SceneInfo& scene, bool meters, Point2 p) {
  if (!meters || !scene.world_from_pixel.has_value()) return p;
  const auto& m = *scene.world_from_pixel;
  const double x = m[0] * p.x + m[1] * p.y + m[2];
  const double y = m[3] * p.x + m[4] * p.y + m[5];
  const double w = m[6] * p.x + m[7] * p.y + m[8];
  return {x / w, y / w};
}

}  // namespace dcm::server
