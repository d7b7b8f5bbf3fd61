#include "predictor/linear_predictor.h"

#include <Eigen/Core>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/status.h"
#include "predictor/constant_velocity.h"

namespace dcm::predictor {
namespace {

constexpr int kStateDim = 6;
constexpr int kObsDim = 2;

// Returns the state index of derivative `order` (0 position, 1 velocity,
// 2 acceleration) of `axis` (0 x, 1 y).
int StateIndex(StateLayout layout, int axis, int order) {
  return layout == StateLayout::kPositionsFirst ? order * kObsDim + axis
                                                : axis * 3 + order;
}

// Fits `initial` to `z` by EM, filters `z` with the fitted model and rolls
// the last filtered mean out `horizon` steps (pykalman: em, filter, then
// m <- A m + b, position C m + d).
absl::StatusOr<LinearPrediction> FitAndRollOut(
    const LinearGaussianModel& initial, const Eigen::MatrixXd& z,
    const LinearPredictor::Options& options, int horizon) {
  LinearPrediction result;
  ASSIGN_OR_RETURN(result.model,
                   Em(initial, z, options.n_iter, options.em_vars));
  const LinearGaussianModel& fitted = result.model;
  ASSIGN_OR_RETURN(const FilterResult filtered, Filter(fitted, z));
  Eigen::VectorXd state = filtered.filtered_means.back();
  result.points.reserve(horizon);
  for (int k = 0; k < horizon; ++k) {
    state = fitted.transition_matrix * state + fitted.transition_offset;
    const Eigen::VectorXd position =
        fitted.observation_matrix * state + fitted.observation_offset;
    const Point2 p{position(0), position(1)};
    if (!IsFinite(p)) {
      return absl::InternalError(
          absl::StrCat("non-finite rollout at step ", k + 1));
    }
    result.points.push_back(p);
  }
  return result;
}

}  // namespace

LinearPredictor::Options LinearPredictor::Options::PykalmanDefaults() {
  Options options;
  options.initial_mean = InitialMean::kZero;
  return options;
}

LinearPredictor::Options LinearPredictor::Options::PaperReading() {
  Options options;
  options.initial_mean = InitialMean::kZero;
  options.em_vars.initial_state_mean = false;
  return options;
}

LinearPredictor::Options LinearPredictor::Options::FirstObservations(
    bool learn_initial_mean) {
  Options options;
  options.initial_mean = InitialMean::kFirstObservations;
  options.em_vars.initial_state_mean = learn_initial_mean;
  return options;
}

absl::StatusOr<LinearPredictor> LinearPredictor::Create(Options options) {
  if (!std::isfinite(options.dt) || options.dt <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("dt must be positive, got ", options.dt));
  }
  if (options.n_iter < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("n_iter must be >= 0, got ", options.n_iter));
  }
  return LinearPredictor(options);
}

LinearGaussianModel LinearPredictor::InitialModel(
    absl::Span<const Point2> observed) const {
  const StateLayout layout = options_.layout;
  const double dt = options_.dt;
  LinearGaussianModel model = LinearGaussianModel::Default(kStateDim, kObsDim);
  model.observation_matrix.setZero();
  for (int axis = 0; axis < kObsDim; ++axis) {
    const int pos = StateIndex(layout, axis, 0);
    const int vel = StateIndex(layout, axis, 1);
    const int acc = StateIndex(layout, axis, 2);
    model.transition_matrix(pos, vel) = dt;
    model.transition_matrix(pos, acc) = 0.5 * dt * dt;
    model.transition_matrix(vel, acc) = dt;
    model.observation_matrix(axis, pos) = 1.0;
  }
  if (options_.initial_mean == InitialMean::kFirstObservations) {
    const Point2 velocity = (1.0 / dt) * (observed[1] - observed[0]);
    model.initial_state_mean(StateIndex(layout, 0, 0)) = observed[0].x;
    model.initial_state_mean(StateIndex(layout, 1, 0)) = observed[0].y;
    model.initial_state_mean(StateIndex(layout, 0, 1)) = velocity.x;
    model.initial_state_mean(StateIndex(layout, 1, 1)) = velocity.y;
  }
  return model;
}

absl::StatusOr<LinearPrediction> LinearPredictor::Predict(
    absl::Span<const Point2> observed, int horizon) const {
  if (observed.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "Linear predictor needs 2 observed points, got ", observed.size()));
  }
  if (horizon < 0)
    return absl::InvalidArgumentError(
        absl::StrCat("horizon ", horizon, " < 0"));
  Eigen::MatrixXd z(static_cast<Eigen::Index>(observed.size()), kObsDim);
  for (size_t t = 0; t < observed.size(); ++t) {
    if (!IsFinite(observed[t])) {
      return absl::InvalidArgumentError(
          absl::StrCat("non-finite observed point ", t));
    }
    z(t, 0) = observed[t].x;
    z(t, 1) = observed[t].y;
  }

  absl::StatusOr<LinearPrediction> fit =
      FitAndRollOut(InitialModel(observed), z, options_, horizon);
  if (fit.ok()) return fit;
  LinearPrediction fallback;
  fallback.fell_back = true;
  fallback.fit_status = fit.status();
  ASSIGN_OR_RETURN(fallback.points, PredictConstantVelocity(observed, horizon));
  return fallback;
}

}  // namespace dcm::predictor
