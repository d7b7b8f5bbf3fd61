#include "predictor/constant_velocity.h"

#include "absl/strings/str_cat.h"

namespace dcm::predictor {

absl::StatusOr<std::vector<Point2>> PredictConstantVelocity(
    absl::Span<const Point2> observed, int horizon) {
  if (observed.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "constant velocity needs 2 observed points, got ", observed.size()));
  }
  if (horizon < 0)
    return absl::InvalidArgumentError(
        absl::StrCat("horizon ", horizon, " < 0"));
  const Point2 last = observed[observed.size() - 1];
  const Point2 previous = observed[observed.size() - 2];
  if (!IsFinite(last) || !IsFinite(previous)) {
    return absl::InvalidArgumentError(
        "last two observed points must be finite");
  }
  const Point2 velocity = last - previous;
  std::vector<Point2> future;
  future.reserve(horizon);
  for (int k = 1; k <= horizon; ++k)
    future.push_back(last + static_cast<double>(k) * velocity);
  return future;
}

}  // namespace dcm::predictor
