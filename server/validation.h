// Checks prediction requests and converts between the request's units and
// the model's pixels. Every error is INVALID_ARGUMENT (or FAILED_PRECONDITION
// for metres on a scene without homography) and starts with the field it is
// about, e.g. "agents[2].observed: expected 8 points, got 7".
//
// Thread-safe (pure functions).
#ifndef DCM_SERVER_VALIDATION_H_
#define DCM_SERVER_VALIDATION_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry.h"
#include "dcm/v1/dcm.pb.h"
#include "serving/servable.h"

namespace dcm::server {

struct RequestLimits {
  // Agents per request (--max-agents).
  int max_agents = 256;
  // Samples per agent (--max-samples); num_samples 0 means 1.
  int max_samples = 20;
  // Candidates per agent a request may ask to select from
  // (--max-candidates; PredictRequest.walkable_candidates).
  int max_candidates = 100;
  // A point is refused when it lies more than this many image sizes beyond
  // the scene's borders (1 = a point may be up to one width left of the
  // image, ...). Checked in pixels.
  double outside_margin = 1.0;
};

// Returns num_samples (0 -> 1), or INVALID_ARGUMENT "num_samples: ...".
absl::StatusOr<int> ValidateNumSamples(int num_samples,
                                       const RequestLimits& limits);

// Returns walkable_candidates, or INVALID_ARGUMENT "walkable_candidates: ..."
// when it is negative or above limits.max_candidates.
absl::StatusOr<int> ValidateWalkableCandidates(int walkable_candidates,
                                               const RequestLimits& limits);

// Returns true for UNITS_METERS (false for pixels / unspecified);
// INVALID_ARGUMENT "units: ..." for an unknown value.
absl::StatusOr<bool> IsMeters(int units);

// Checks the agents of `request` (count, ids, obs_len points each, finite)
// and returns their tracks converted to pixels of `scene`, checked against
// the scene's size. With scene == nullptr (map-free fallback) the points stay
// in the request's units and no size check is made. Metres on a scene
// without homography: FAILED_PRECONDITION "units: ...".
absl::StatusOr<std::vector<std::vector<Point2>>> ValidateTracks(
    const google::protobuf::RepeatedPtrField<dcm::v1::AgentTrack>& agents,
    bool meters, int obs_len, const serving::SceneInfo* scene,
    const RequestLimits& limits);

// Converts pixel point `p` of `scene` to the response's units.
// Precondition: when `meters`, scene.world_from_pixel is set.
Point2 PixelsToUnits(const serving::SceneInfo& scene, bool meters, Point2 p);

}  // namespace dcm::server

#endif  // DCM_SERVER_VALIDATION_H_
