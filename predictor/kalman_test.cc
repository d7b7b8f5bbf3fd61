#include "predictor/kalman.h"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <cmath>
#include <vector>

#include "common/rng.h"
#include "gtest/gtest.h"

namespace dcm::predictor {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// 1-D random walk: A = C = Q = R = Sigma0 = 1, mu0 = 0 (pykalman's defaults
// for n = m = 1), observed z = 1, 2, 3.
MatrixXd RandomWalkObservations() {
  return (MatrixXd(3, 1) << 1, 2, 3).finished();
}

// A 2-state constant-velocity model observed in position only, with
// non-default parameters so that every term of the formulas matters.
LinearGaussianModel ConstantVelocityModel() {
  LinearGaussianModel model = LinearGaussianModel::Default(2, 1);
  model.transition_matrix << 1, 1, 0, 1;
  model.transition_covariance << 0.1, 0.02, 0.02, 0.2;
  model.observation_covariance << 0.5;
  model.initial_state_mean << 1, 0.5;
  model.initial_state_covariance << 2, 0.3, 0.3, 1;
  return model;
}
MatrixXd ConstantVelocityObservations() {
  return (MatrixXd(5, 1) << 1.2, 1.9, 3.1, 3.9, 5.2).finished();
}

TEST(KalmanTest, DefaultsArePykalmans) {
  const LinearGaussianModel model = LinearGaussianModel::Default(3, 2);
  EXPECT_TRUE(model.Validate().ok());
  EXPECT_EQ(model.observation_matrix, MatrixXd::Identity(2, 3));  // eye(m, n)
  EXPECT_EQ(model.initial_state_mean, VectorXd::Zero(3));
  EXPECT_EQ(model.transition_covariance, MatrixXd::Identity(3, 3));
  LinearGaussianModel bad = model;
  bad.observation_covariance = MatrixXd::Identity(3, 3);
  EXPECT_EQ(bad.Validate().code(), absl::StatusCode::kInvalidArgument);
}

TEST(KalmanTest, FilterMatchesHandComputedRandomWalk) {
  // t=0: m- = 0, P- = 1; S = 2, K = 1/2; m = 1/2, P = 1/2.
  // t=1: m- = 1/2, P- = 3/2; S = 5/2, K = 3/5; m = 1/2 + 3/5 * 3/2 = 7/5, P =
  // 3/5. t=2: m- = 7/5, P- = 8/5; S = 13/5, K = 8/13; m = 7/5 + 8/13 * 8/5 =
  // 31/13,
  //      P = 8/5 * 5/13 = 8/13.
  const absl::StatusOr<FilterResult> f =
      Filter(LinearGaussianModel::Default(1, 1), RandomWalkObservations());
  ASSERT_TRUE(f.ok()) << f.status();
  const double predicted_mean[] = {0, 0.5, 1.4};
  const double predicted_cov[] = {1, 1.5, 1.6};
  const double gain[] = {0.5, 0.6, 8.0 / 13};
  const double mean[] = {0.5, 1.4, 31.0 / 13};
  const double cov[] = {0.5, 0.6, 8.0 / 13};
  for (int t = 0; t < 3; ++t) {
    EXPECT_NEAR(f->predicted_means[t](0), predicted_mean[t], 1e-14) << t;
    EXPECT_NEAR(f->predicted_covariances[t](0, 0), predicted_cov[t], 1e-14)
        << t;
    EXPECT_NEAR(f->gains[t](0, 0), gain[t], 1e-14) << t;
    EXPECT_NEAR(f->filtered_means[t](0), mean[t], 1e-14) << t;
    EXPECT_NEAR(f->filtered_covariances[t](0, 0), cov[t], 1e-14) << t;
  }
}

TEST(KalmanTest, SmootherMatchesHandComputedRandomWalk) {
  // t=2: m^s = 31/13, P^s = 8/13 (the filtered values).
  // t=1: J = (3/5)/(8/5) = 3/8; m^s = 7/5 + 3/8 (31/13 - 7/5) = 23/13;
  //      P^s = 3/5 + 9/64 (8/13 - 8/5) = 6/13.
  // t=0: J = (1/2)/(3/2) = 1/3; m^s = 1/2 + 1/3 (23/13 - 1/2) = 12/13;
  //      P^s = 1/2 + 1/9 (6/13 - 3/2) = 5/13.
  // Lag one: V_1 = P^s_1 J_0 = 2/13, V_2 = P^s_2 J_1 = 3/13.
  const LinearGaussianModel model = LinearGaussianModel::Default(1, 1);
  const absl::StatusOr<FilterResult> f =
      Filter(model, RandomWalkObservations());
  ASSERT_TRUE(f.ok()) << f.status();
  const SmootherResult s = Smooth(model, *f);
  const std::vector<MatrixXd> v = LagOneCovariances(s);
  ASSERT_EQ(s.means.size(), 3u);
  ASSERT_EQ(s.gains.size(), 2u);
  ASSERT_EQ(v.size(), 3u);
  const double mean[] = {12.0 / 13, 23.0 / 13, 31.0 / 13};
  const double cov[] = {5.0 / 13, 6.0 / 13, 8.0 / 13};
  for (int t = 0; t < 3; ++t) {
    EXPECT_NEAR(s.means[t](0), mean[t], 1e-14) << t;
    EXPECT_NEAR(s.covariances[t](0, 0), cov[t], 1e-14) << t;
  }
  EXPECT_NEAR(s.gains[0](0, 0), 1.0 / 3, 1e-14);
  EXPECT_NEAR(s.gains[1](0, 0), 3.0 / 8, 1e-14);
  EXPECT_EQ(v[0](0, 0), 0.0);
  EXPECT_NEAR(v[1](0, 0), 2.0 / 13, 1e-14);
  EXPECT_NEAR(v[2](0, 0), 3.0 / 13, 1e-14);
}

// The smoother and lag-one covariances of a multivariate model equal the
// batch posterior: with all states stacked, the posterior information matrix
// Lambda is block tridiagonal, the means solve Lambda x = eta, and the
// covariances are the blocks of Lambda^-1. This checks the matrix algebra
// (transposes, products) that the 1-D case cannot.
TEST(KalmanTest, SmootherMatchesBatchPosterior) {
  const LinearGaussianModel model = ConstantVelocityModel();
  const MatrixXd z = ConstantVelocityObservations();
  const int n = 2;
  const int num_steps = static_cast<int>(z.rows());
  const MatrixXd& a = model.transition_matrix;
  const MatrixXd& c = model.observation_matrix;
  const MatrixXd q_inv = model.transition_covariance.inverse();
  const MatrixXd r_inv = model.observation_covariance.inverse();
  MatrixXd info = MatrixXd::Zero(n * num_steps, n * num_steps);
  VectorXd eta = VectorXd::Zero(n * num_steps);
  info.block(0, 0, n, n) += model.initial_state_covariance.inverse();
  eta.segment(0, n) +=
      model.initial_state_covariance.inverse() * model.initial_state_mean;
  for (int t = 0; t < num_steps; ++t) {
    info.block(n * t, n * t, n, n) += c.transpose() * r_inv * c;
    eta.segment(n * t, n) += c.transpose() * r_inv * z.row(t).transpose();
    if (t + 1 < num_steps) {  // (x_{t+1} - A x_t)^T Q^-1 (x_{t+1} - A x_t)
      info.block(n * t, n * t, n, n) += a.transpose() * q_inv * a;
      info.block(n * (t + 1), n * (t + 1), n, n) += q_inv;
      info.block(n * (t + 1), n * t, n, n) -= q_inv * a;
      info.block(n * t, n * (t + 1), n, n) -= a.transpose() * q_inv;
    }
  }
  const MatrixXd posterior_cov = info.inverse();
  const VectorXd posterior_mean = info.ldlt().solve(eta);

  const absl::StatusOr<FilterResult> f = Filter(model, z);
  ASSERT_TRUE(f.ok()) << f.status();
  const SmootherResult s = Smooth(model, *f);
  const std::vector<MatrixXd> v = LagOneCovariances(s);
  for (int t = 0; t < num_steps; ++t) {
    EXPECT_TRUE(s.means[t].isApprox(posterior_mean.segment(n * t, n), 1e-10))
        << t;
    EXPECT_TRUE(s.covariances[t].isApprox(
        posterior_cov.block(n * t, n * t, n, n), 1e-10))
        << t;
    if (t > 0) {
      EXPECT_TRUE(
          v[t].isApprox(posterior_cov.block(n * t, n * (t - 1), n, n), 1e-10))
          << t;
    }
  }
}

TEST(KalmanTest, OneEmIterationMatchesHandComputedRandomWalk) {
  // From the smoothed moments above (m^s = 12, 23, 31 over 13; P^s = 5, 6, 8
  // over 13; V_1 = 2/13, V_2 = 3/13), with pykalman's default em_vars:
  //   R = 1/3 sum[(z - m^s)^2 + P^s] = 1/3 (66 + 87 + 168)/169 = 107/169
  //   Q = 1/2 sum[(m^s_{t+1} - m^s_t)^2 + P^s_t + P^s_{t+1} - 2 V_{t+1}]
  //     = 1/2 (212 + 168)/169 = 190/169
  //   mu0 = m^s_0 = 12/13; Sigma0 = P^s_0 = 5/13 (mu0 learned).
  const absl::StatusOr<LinearGaussianModel> fit =
      Em(LinearGaussianModel::Default(1, 1), RandomWalkObservations(), 1);
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_NEAR(fit->observation_covariance(0, 0), 107.0 / 169, 1e-14);
  EXPECT_NEAR(fit->transition_covariance(0, 0), 190.0 / 169, 1e-14);
  EXPECT_NEAR(fit->initial_state_mean(0), 12.0 / 13, 1e-14);
  EXPECT_NEAR(fit->initial_state_covariance(0, 0), 5.0 / 13, 1e-14);
  EXPECT_EQ(fit->transition_matrix(0, 0), 1.0);  // Not learned.
  EXPECT_EQ(fit->observation_offset(0), 0.0);
}

TEST(KalmanTest, ZeroIterationsReturnsTheInitialModel) {
  const absl::StatusOr<LinearGaussianModel> fit =
      Em(ConstantVelocityModel(), ConstantVelocityObservations(), 0);
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_EQ(fit->transition_covariance,
            ConstantVelocityModel().transition_covariance);
}

// One iteration with mu0 held fixed: Q, R and Sigma0 equal the M-step
// formulas recomputed here from the E-step's smoothed moments, written in the
// second-moment form E[x x^T] (algebraically equal to pykalman's residual
// form, so a wrong term in either shows up).
TEST(KalmanTest, OneEmIterationMatchesFormulasWithFixedInitialMean) {
  const LinearGaussianModel model = ConstantVelocityModel();
  const MatrixXd z = ConstantVelocityObservations();
  const int num_steps = static_cast<int>(z.rows());
  const absl::StatusOr<FilterResult> f = Filter(model, z);
  ASSERT_TRUE(f.ok()) << f.status();
  const SmootherResult s = Smooth(model, *f);
  const std::vector<MatrixXd> v = LagOneCovariances(s);
  auto second = [&](int t) -> MatrixXd {  // E[x_t x_t^T]
    return s.covariances[t] + s.means[t] * s.means[t].transpose();
  };
  auto cross = [&](int t) -> MatrixXd {  // E[x_t x_{t-1}^T]
    return v[t] + s.means[t] * s.means[t - 1].transpose();
  };
  const MatrixXd& a = model.transition_matrix;
  const MatrixXd& c = model.observation_matrix;
  MatrixXd q = MatrixXd::Zero(2, 2);
  for (int t = 1; t < num_steps; ++t) {
    q += second(t) - cross(t) * a.transpose() - a * cross(t).transpose() +
         a * second(t - 1) * a.transpose();
  }
  q /= num_steps - 1;
  MatrixXd r = MatrixXd::Zero(1, 1);
  for (int t = 0; t < num_steps; ++t) {
    const VectorXd zt = z.row(t).transpose();
    r += zt * zt.transpose() - c * s.means[t] * zt.transpose() -
         zt * s.means[t].transpose() * c.transpose() +
         c * second(t) * c.transpose();
  }
  r /= num_steps;
  const VectorXd mu0 = model.initial_state_mean;  // Fixed, not m^s_0.
  const MatrixXd sigma0 = second(0) - mu0 * s.means[0].transpose() -
                          s.means[0] * mu0.transpose() + mu0 * mu0.transpose();

  EmVars vars;
  vars.initial_state_mean = false;
  const absl::StatusOr<LinearGaussianModel> fit = Em(model, z, 1, vars);
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_TRUE(fit->transition_covariance.isApprox(q, 1e-12))
      << fit->transition_covariance;
  EXPECT_TRUE(fit->observation_covariance.isApprox(r, 1e-12))
      << fit->observation_covariance;
  EXPECT_TRUE(fit->initial_state_covariance.isApprox(sigma0, 1e-12));
  EXPECT_EQ(fit->initial_state_mean, mu0);
  // Sigma0 differs from P^s_0 exactly by the outer product of m^s_0 - mu0.
  const VectorXd shift = s.means[0] - mu0;
  EXPECT_GT(shift.norm(), 0.1);
  EXPECT_TRUE((fit->initial_state_covariance - s.covariances[0])
                  .isApprox(shift * shift.transpose(), 1e-9));
}

TEST(KalmanTest, EmRejectsBadArguments) {
  const LinearGaussianModel model = LinearGaussianModel::Default(1, 1);
  EXPECT_EQ(
      Em(model, MatrixXd::Ones(1, 1), 10).status().code(),
      absl::StatusCode::kInvalidArgument);  // T < 2: Q's divisor T-1 is 0.
  EXPECT_EQ(Em(model, RandomWalkObservations(), -1).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Em(model, MatrixXd::Ones(3, 2), 1).status().code(),
            absl::StatusCode::kInvalidArgument);  // Two columns, m = 1.
}

// A long simulated 2-D random walk with correlated process and observation
// noise: x_{t+1} = x_t + w, z_t = x_t + v. EM (Q, R, mu0, Sigma0 learned,
// starting from Q = R = I) recovers Q and R.
//
// Tolerance: 0.25 absolute per entry. The estimate's own sampling error sets
// the floor: running this setup with 20 seeds (T = 5000, 200 iterations) gave
// an RMS entry error of 0.055 for Q and 0.041 for R, and a worst entry error
// of 0.145, so 0.25 is ~4.5 standard errors. 200 iterations converge to
// better than 1e-3 (the change over 200 more). A wrong M-step term is far
// larger: dropping C P^s C^T from R moves Q by ~2 and R by ~1. Subtler slips
// (divisors, transposes of V) are caught by the exact one-iteration tests.
TEST(KalmanTest, EmRecoversNoiseCovariancesOfSimulatedRandomWalk) {
  constexpr int kSteps = 5000;
  MatrixXd q_true(2, 2);
  q_true << 2.0, 0.5, 0.5, 1.0;
  MatrixXd r_true(2, 2);
  r_true << 1.0, -0.3, -0.3, 0.5;
  const MatrixXd q_chol = q_true.llt().matrixL();
  const MatrixXd r_chol = r_true.llt().matrixL();
  Rng rng(20240611);
  auto normal2 = [&rng] {
    return (VectorXd(2) << rng.Normal(), rng.Normal()).finished();
  };
  MatrixXd z(kSteps, 2);
  VectorXd x = (VectorXd(2) << 10.0, -5.0).finished();
  for (int t = 0; t < kSteps; ++t) {
    if (t > 0) x += q_chol * normal2();
    z.row(t) = (x + r_chol * normal2()).transpose();
  }
  const absl::StatusOr<LinearGaussianModel> fit =
      Em(LinearGaussianModel::Default(2, 2), z, 200);
  ASSERT_TRUE(fit.ok()) << fit.status();
  const MatrixXd q_error = fit->transition_covariance - q_true;
  const MatrixXd r_error = fit->observation_covariance - r_true;
  EXPECT_LT(q_error.cwiseAbs().maxCoeff(), 0.25) << "Q =\n"
                                                 << fit->transition_covariance;
  EXPECT_LT(r_error.cwiseAbs().maxCoeff(), 0.25) << "R =\n"
                                                 << fit->observation_covariance;
}

TEST(PseudoInverseTest, InvertsRegularAndZeroesNullSpace) {
  MatrixXd m(2, 2);
  m << 4, 1, 2, 3;
  EXPECT_TRUE(PseudoInverse(m).isApprox(m.inverse(), 1e-14));
  // Rank one: pinv(u u^T) = u u^T / |u|^4.
  const VectorXd u = (VectorXd(3) << 1, 2, 2).finished();
  const MatrixXd rank_one = u * u.transpose();
  EXPECT_TRUE(PseudoInverse(rank_one).isApprox(rank_one / 81.0, 1e-12));
  EXPECT_TRUE(PseudoInverse(MatrixXd::Zero(2, 2)).isZero());
}

}  // namespace
}  // namespace dcm::predictor
