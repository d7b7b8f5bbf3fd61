// Constant-velocity baseline: repeats the last observed displacement.
#ifndef DCM_PREDICTOR_CONSTANT_VELOCITY_H_
#define DCM_PREDICTOR_CONSTANT_VELOCITY_H_

#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/geometry.h"

namespace dcm::predictor {

// Returns `horizon` points x_O + k (x_O - x_{O-1}), k = 1..horizon, where x_O
// is the last of `observed`. Fails with INVALID_ARGUMENT if `observed` has
// fewer than 2 points, the last two are not finite, or `horizon` < 0
// (horizon 0 gives an empty result). Thread-safe (a pure function).
absl::StatusOr<std::vector<Point2>> PredictConstantVelocity(
    absl::Span<const Point2> observed, int horizon);

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_CONSTANT_VELOCITY_H_
