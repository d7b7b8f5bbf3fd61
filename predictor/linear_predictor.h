// The paper's "Linear" baseline: per trajectory, a constant-acceleration
// Kalman filter whose noise parameters are fitted by EM (pykalman 0.9.5's
// algorithm, see kalman.h) on the observed points only, then extrapolated.
// Choices and their reasons: docs/baselines.md.
#ifndef DCM_PREDICTOR_LINEAR_PREDICTOR_H_
#define DCM_PREDICTOR_LINEAR_PREDICTOR_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/geometry.h"
#include "predictor/kalman.h"

namespace dcm::predictor {

// Order of the six state components. EM's result does not depend on it (the
// initial Q = Sigma0 = I are permutation invariant); it only changes how the
// fitted matrices read.
enum class StateLayout {
  // [x, y, vx, vy, ax, ay]; C is then pykalman's default eye(2, 6).
  kPositionsFirst,
  // [x, vx, ax, y, vy, ay].
  kPerAxis,
};

// How the EM's starting mu0 is set (Sigma0 always starts at I, as pykalman).
enum class InitialMean {
  // mu0 = 0, pykalman's default.
  kZero,
  // Position z_0, velocity (z_1 - z_0) / dt, acceleration 0.
  kFirstObservations,
};

// Output of LinearPredictor::Predict.
struct LinearPrediction {
  std::vector<Point2> points;  // `horizon` predicted positions.
  // True if the Kalman fit or rollout failed or went non-finite and `points`
  // is the constant-velocity prediction instead. Callers count these.
  bool fell_back = false;
  absl::Status fit_status;    // Why it fell back; OK otherwise.
  LinearGaussianModel model;  // The fitted model (meaningless if fell_back).
};

// Fits and extrapolates one constant-acceleration Kalman filter per call.
// Immutable after Create; cheap to copy; thread-safe.
class LinearPredictor {
 public:
  struct Options {
    // State component order. Default: kPositionsFirst.
    StateLayout layout = StateLayout::kPositionsFirst;
    // Time step of the transition matrix, in sampled frames. Default: 1 (one
    // observation interval, 0.4 s on ETH/UCY), so velocities are px/step.
    double dt = 1.0;
    // Starting mu0 of EM. Default: kFirstObservations.
    InitialMean initial_mean = InitialMean::kFirstObservations;
    // Variables EM learns. Default: pykalman's default em_vars (Q, R, mu0,
    // Sigma0); A and C stay the constant-acceleration model, b = d = 0.
    EmVars em_vars;
    // EM iterations, run exactly. Default: 10, pykalman's em() default.
    int n_iter = 10;

    // (a) pykalman literally: mu0 starts at 0; Q, R, mu0, Sigma0 learned.
    static Options PykalmanDefaults();
    // (b) The paper's wording: only Sigma0, Q, R learned; mu0 fixed at 0.
    static Options PaperReading();
    // (c) mu0 from the first two observations, learned or held fixed.
    // FirstObservations(true) equals the default Options.
    static Options FirstObservations(bool learn_initial_mean);
  };

  // Returns a predictor. Fails with INVALID_ARGUMENT if dt is not a positive
  // finite number or n_iter < 0.
  static absl::StatusOr<LinearPredictor> Create(Options options);

  // Fits the model on `observed` (the O observed positions, oldest first) and
  // returns `horizon` future positions C m + d for m <- A m + b rolled out
  // from the last filtered mean. Falls back to PredictConstantVelocity (and
  // says so in the result) if EM, the filter or the rollout fails or goes
  // non-finite. Fails with INVALID_ARGUMENT if `observed` has fewer than 2
  // points or a non-finite point, or horizon < 0.
  absl::StatusOr<LinearPrediction> Predict(absl::Span<const Point2> observed,
                                           int horizon) const;

  // Returns the model EM starts from for `observed` (which must hold at least
  // 2 points if initial_mean is kFirstObservations): constant-acceleration A,
  // C picking positions, b = d = 0, Q = R = Sigma0 = I, mu0 per initial_mean.
  LinearGaussianModel InitialModel(absl::Span<const Point2> observed) const;

  const Options& options() const { return options_; }

 private:
  explicit LinearPredictor(Options options) : options_(options) {}

  Options options_;
};

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_LINEAR_PREDICTOR_H_
