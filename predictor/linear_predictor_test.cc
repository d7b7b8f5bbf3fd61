#include "predictor/linear_predictor.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "common/rng.h"
#include "gtest/gtest.h"
#include "predictor/constant_velocity.h"

namespace dcm::predictor {
namespace {

constexpr int kObserved = 10;  // The paper's O.
constexpr int kHorizon = 8;    // The paper's P.

LinearPredictor MakePredictor(const LinearPredictor::Options& options) {
  absl::StatusOr<LinearPredictor> predictor = LinearPredictor::Create(options);
  EXPECT_TRUE(predictor.ok()) << predictor.status();
  return *predictor;
}

// x = 100 + 3t + t^2/4, y = 400 - 2t + t^2/10 (pixel-like magnitudes).
Point2 AcceleratingPoint(int t) {
  return {100 + 3.0 * t + 0.25 * t * t, 400 - 2.0 * t + 0.1 * t * t};
}

// Max over the horizon of the distance to the exact accelerating track.
double MaxErrorOnAcceleratingTrack(const LinearPredictor::Options& options) {
  std::vector<Point2> observed;
  for (int t = 0; t < kObserved; ++t) observed.push_back(AcceleratingPoint(t));
  const absl::StatusOr<LinearPrediction> p =
      MakePredictor(options).Predict(observed, kHorizon);
  EXPECT_TRUE(p.ok()) << p.status();
  EXPECT_FALSE(p->fell_back) << p->fit_status;
  EXPECT_EQ(p->points.size(), static_cast<size_t>(kHorizon));
  double max_error = 0.0;
  for (int k = 0; k < kHorizon; ++k) {
    max_error = std::max(
        max_error, Distance(p->points[k], AcceleratingPoint(kObserved + k)));
  }
  return max_error;
}

// Observations of x = 200 + 5t, y = 300 + 2t with N(0, 1 px) noise per axis.
std::vector<Point2> NoisyStraightTrack(uint64_t seed) {
  Rng rng(seed);
  std::vector<Point2> observed;
  for (int t = 0; t < kObserved; ++t) {
    observed.push_back(
        {200 + 5.0 * t + rng.Normal(), 300 + 2.0 * t + rng.Normal()});
  }
  return observed;
}

TEST(LinearPredictorTest, CreateRejectsBadOptions) {
  LinearPredictor::Options options;
  options.dt = 0.0;
  EXPECT_EQ(LinearPredictor::Create(options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.dt = 1.0;
  options.n_iter = -1;
  EXPECT_EQ(LinearPredictor::Create(options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(LinearPredictorTest, InitialModelIsConstantAccelerationInTheChosenLayout) {
  LinearPredictor::Options options;
  options.layout = StateLayout::kPerAxis;  // [x, vx, ax, y, vy, ay]
  options.dt = 0.5;
  const LinearGaussianModel model = MakePredictor(options).InitialModel(
      std::vector<Point2>{{10, 20}, {11, 23}});
  Eigen::MatrixXd axis(3, 3);
  axis << 1, 0.5, 0.125, 0, 1, 0.5, 0, 0, 1;
  EXPECT_EQ(model.transition_matrix.block(0, 0, 3, 3), axis);
  EXPECT_EQ(model.transition_matrix.block(3, 3, 3, 3), axis);
  EXPECT_TRUE(model.transition_matrix.block(0, 3, 3, 3).isZero());
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(2, 6);
  c(0, 0) = c(1, 3) = 1;
  EXPECT_EQ(model.observation_matrix, c);
  Eigen::VectorXd mu0(6);
  mu0 << 10, 2, 0, 20, 6, 0;  // Velocity (z_1 - z_0) / dt.
  EXPECT_EQ(model.initial_state_mean, mu0);
  EXPECT_EQ(model.initial_state_covariance, Eigen::MatrixXd::Identity(6, 6));
  EXPECT_TRUE(MakePredictor(LinearPredictor::Options::PaperReading())
                  .InitialModel(std::vector<Point2>{{10, 20}, {11, 23}})
                  .initial_state_mean.isZero());
}

// Noise-free constant acceleration: EM shrinks R (to ~0.02 px^2 after 10
// iterations) so the filter follows the track and the extrapolation is
// nearly exact (measured max error 4e-4 px learned, 5e-3 px fixed mu0).
// Constant velocity would be off by ~18 px at step 8.
TEST(LinearPredictorTest, PredictsAnExactConstantAccelerationTrack) {
  EXPECT_LT(MaxErrorOnAcceleratingTrack(LinearPredictor::Options()), 0.05);
  EXPECT_LT(MaxErrorOnAcceleratingTrack(
                LinearPredictor::Options::FirstObservations(false)),
            0.05);
}

// pykalman's literal mu0 = 0 (learned or not) starts EM hundreds of pixels
// from the data; 10 iterations do not recover (R grows to ~250 px^2 and the
// filter lags). This is why the default starts mu0 at the first observations
// (docs/baselines.md). If this ever passes below 50 px, revisit the default.
TEST(LinearPredictorTest, ZeroInitialMeanVariantsAreFarOffInPixelCoordinates) {
  EXPECT_GT(
      MaxErrorOnAcceleratingTrack(LinearPredictor::Options::PykalmanDefaults()),
      50.0);
  EXPECT_GT(
      MaxErrorOnAcceleratingTrack(LinearPredictor::Options::PaperReading()),
      50.0);
}

// Noisy straight tracks: with 10 points EM fits 51 free parameters, so the
// fitted model follows part of the noise and the extrapolated acceleration is
// noisy. Over 1000 seeds the median FDE was 22 px and the worst distance of a
// predicted point from the line 83 px (at 5.4 px/step, 8 steps ahead). The
// bounds below (median FDE < 35 px, every point within 120 px of the line)
// hold with margin yet fail for a broken fit (e.g. mu0 = 0: ~250 px off).
TEST(LinearPredictorTest, StaysNearANoisyStraightTrack) {
  const LinearPredictor predictor = MakePredictor(LinearPredictor::Options());
  std::vector<double> final_errors;
  for (uint64_t seed = 1; seed <= 50; ++seed) {
    const absl::StatusOr<LinearPrediction> p =
        predictor.Predict(NoisyStraightTrack(seed), kHorizon);
    ASSERT_TRUE(p.ok()) << p.status();
    ASSERT_FALSE(p->fell_back) << p->fit_status;
    for (const Point2& q : p->points) {
      ASSERT_TRUE(IsFinite(q));
      // Distance from the line through (200, 300) with direction (5, 2).
      const double off_line =
          std::abs(2 * (q.x - 200) - 5 * (q.y - 300)) / std::sqrt(29.0);
      EXPECT_LT(off_line, 120.0) << "seed " << seed;
    }
    const Point2 truth{200 + 5.0 * (kObserved + kHorizon - 1),
                       300 + 2.0 * (kObserved + kHorizon - 1)};
    final_errors.push_back(Distance(p->points.back(), truth));
  }
  std::nth_element(final_errors.begin(), final_errors.begin() + 25,
                   final_errors.end());
  EXPECT_LT(final_errors[25], 35.0);
}

// EM's starting Q = Sigma0 = I are permutation invariant, so the state order
// changes nothing but rounding.
TEST(LinearPredictorTest, StateLayoutDoesNotChangeThePrediction) {
  LinearPredictor::Options per_axis;
  per_axis.layout = StateLayout::kPerAxis;
  const std::vector<Point2> observed = NoisyStraightTrack(7);
  const absl::StatusOr<LinearPrediction> a =
      MakePredictor(LinearPredictor::Options()).Predict(observed, kHorizon);
  const absl::StatusOr<LinearPrediction> b =
      MakePredictor(per_axis).Predict(observed, kHorizon);
  ASSERT_TRUE(a.ok() && b.ok());
  for (int k = 0; k < kHorizon; ++k) {
    EXPECT_NEAR(a->points[k].x, b->points[k].x, 1e-6);
    EXPECT_NEAR(a->points[k].y, b->points[k].y, 1e-6);
  }
}

// Coordinates of 1e200 are finite, but their squares overflow in the R
// update, so EM goes non-finite and the predictor falls back.
TEST(LinearPredictorTest, FallsBackToConstantVelocityWhenTheFitGoesNonFinite) {
  std::vector<Point2> observed;
  for (int t = 0; t < kObserved; ++t)
    observed.push_back({1e200 * (1 + t), -1e200});
  const absl::StatusOr<LinearPrediction> p =
      MakePredictor(LinearPredictor::Options()).Predict(observed, kHorizon);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_TRUE(p->fell_back);
  EXPECT_FALSE(p->fit_status.ok());
  EXPECT_EQ(p->points, *PredictConstantVelocity(observed, kHorizon));
}

TEST(LinearPredictorTest, RejectsBadInputsAndAllowsZeroHorizon) {
  const LinearPredictor predictor = MakePredictor(LinearPredictor::Options());
  EXPECT_EQ(
      predictor.Predict(std::vector<Point2>{{1, 1}}, kHorizon).status().code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(predictor.Predict(std::vector<Point2>{{1, 1}, {2, NAN}}, kHorizon)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(predictor.Predict(NoisyStraightTrack(1), -1).status().code(),
            absl::StatusCode::kInvalidArgument);
  const absl::StatusOr<LinearPrediction> empty =
      predictor.Predict(NoisyStraightTrack(1), 0);
  ASSERT_TRUE(empty.ok());
  EXPECT_TRUE(empty->points.empty());
  EXPECT_FALSE(empty->fell_back);
}

}  // namespace
}  // namespace dcm::predictor
