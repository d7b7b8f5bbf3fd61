// Displacement metrics of the Deep Context Maps paper (and Social GAN):
//   ADE = 1/(N*P) sum_i sum_t ||y_it - yhat_it||
//   FDE = 1/N sum_i ||y_iP - yhat_iP||
// Units are whatever the points are in; accumulate pixels and metres in
// separate accumulators.
#ifndef DCM_PREDICTOR_METRICS_H_
#define DCM_PREDICTOR_METRICS_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/geometry.h"

namespace dcm::predictor {

// One agent's future (or a prediction of it): P points, one per step.
using Trajectory = std::vector<Point2>;

// Errors of one predicted trajectory against its truth.
struct Displacement {
  double ade = 0.0;  // Mean over the P steps of the L2 error.
  double fde = 0.0;  // L2 error at the last step.
};

// Returns the ADE/FDE of `prediction` against `truth`. Fails with
// INVALID_ARGUMENT if the lengths differ, are zero, or a point is not finite.
absl::StatusOr<Displacement> ComputeDisplacement(
    absl::Span<const Point2> prediction, absl::Span<const Point2> truth);

// Mean ADE/FDE over everything added to an accumulator.
struct DisplacementStats {
  double ade = 0.0;   // NaN when count == 0.
  double fde = 0.0;   // NaN when count == 0.
  int64_t count = 0;  // Number of agent trajectories (N).
};

// How AddBestOfK picks one of K samples.
enum class BestOfK {
  // For each agent separately, the minimum over samples of its ADE and,
  // independently, of its FDE (the two minima may come from different samples).
  kPerAgent,
  // Social GAN's scripts/evaluate_model.py: per window, the sample whose SUM of
  // ADE over the window's agents is smallest, and independently the sample
  // whose sum of FDE is smallest; every agent then uses that sample.
  kPerWindow,
};

// Accumulates ADE/FDE over agents. All trajectories added to one accumulator
// must have the same length P (the paper's 1/(N*P) normaliser); the first
// successful call fixes P. Every method that fails leaves the accumulator
// unchanged. Not thread-safe; cheap to copy.
class DisplacementAccumulator {
 public:
  // Adds one agent. Fails with INVALID_ARGUMENT if the lengths differ, are
  // zero, differ from P, or a point is not finite.
  absl::Status Add(absl::Span<const Point2> prediction,
                   absl::Span<const Point2> truth);

  // Adds every agent of one window, choosing among K samples per `mode`.
  // `samples[k][i]` is sample k for agent i (truth `truths[i]`). Fails with
  // INVALID_ARGUMENT if K == 0, a sample has a different number of agents than
  // `truths`, or any trajectory fails Add's checks. With K == 1 both modes
  // equal calling Add per agent; a window with no agents adds nothing.
  absl::Status AddBestOfK(absl::Span<const std::vector<Trajectory>> samples,
                          absl::Span<const Trajectory> truths, BestOfK mode);

  // Returns the mean ADE (sum of step errors / (N*P)), mean FDE and N.
  DisplacementStats Stats() const;

  // Returns N, the number of agents added so far.
  int64_t count() const { return count_; }

 private:
  int horizon_ = 0;               // P; 0 until the first agent is added.
  double step_error_sum_ = 0.0;   // Sum over agents and steps of the L2 error.
  double final_error_sum_ = 0.0;  // Sum over agents of the last-step error.
  int64_t count_ = 0;
};

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_METRICS_H_
