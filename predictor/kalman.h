// Linear-Gaussian state-space model with a Kalman filter, RTS smoother and
// EM, reproducing pykalman 0.9.5's KalmanFilter (filter, smooth, em) for
// time-invariant matrices. The algorithm is documented equation by equation in
// shared/docs/KALMAN_EM.md; every matrix inverse is a pseudo-inverse as in
// pykalman. Missing (masked) observations are not supported.
#ifndef DCM_PREDICTOR_KALMAN_H_
#define DCM_PREDICTOR_KALMAN_H_

#include <Eigen/Core>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dcm::predictor {

//   x_{t+1} = A x_t + b + w_t,  w_t ~ N(0, Q)
//   z_t     = C x_t + d + v_t,  v_t ~ N(0, R)
//   x_0 ~ N(mu0, Sigma0)
// State dimension n, observation dimension m.
struct LinearGaussianModel {
  Eigen::MatrixXd transition_matrix;         // A, n x n.
  Eigen::VectorXd transition_offset;         // b, n.
  Eigen::MatrixXd transition_covariance;     // Q, n x n.
  Eigen::MatrixXd observation_matrix;        // C, m x n.
  Eigen::VectorXd observation_offset;        // d, m.
  Eigen::MatrixXd observation_covariance;    // R, m x m.
  Eigen::VectorXd initial_state_mean;        // mu0, n.
  Eigen::MatrixXd initial_state_covariance;  // Sigma0, n x n.

  // Returns pykalman's defaults: A = I, b = 0, Q = I, C = eye(m, n) (picks
  // the first m state components), d = 0, R = I, mu0 = 0, Sigma0 = I.
  // Requires state_dim >= 1 and obs_dim >= 1.
  static LinearGaussianModel Default(int state_dim, int obs_dim);

  int state_dim() const { return static_cast<int>(transition_matrix.rows()); }
  int obs_dim() const { return static_cast<int>(observation_matrix.rows()); }

  // Returns INVALID_ARGUMENT if the shapes are inconsistent or an entry is
  // not finite.
  absl::Status Validate() const;
};

// Which parameters EM re-estimates; the others stay at their given values.
// The defaults are pykalman's constructor default em_vars (Q, R, mu0, Sigma0).
struct EmVars {
  bool transition_matrix = false;
  bool observation_matrix = false;
  bool transition_offset = false;
  bool observation_offset = false;
  bool transition_covariance = true;
  bool observation_covariance = true;
  bool initial_state_mean = true;
  bool initial_state_covariance = true;

  // Returns pykalman's em_vars='all'.
  static EmVars All();
};

// Forward-filter output; every vector has one entry per time step t = 0..T-1.
struct FilterResult {
  std::vector<Eigen::VectorXd> predicted_means;  // m-_t = E[x_t | z_0..t-1].
  std::vector<Eigen::MatrixXd> predicted_covariances;  // P-_t.
  std::vector<Eigen::MatrixXd> gains;                  // K_t, n x m.
  std::vector<Eigen::VectorXd> filtered_means;         // m_t = E[x_t | z_0..t].
  std::vector<Eigen::MatrixXd> filtered_covariances;   // P_t.
};

// RTS smoother output (conditioned on all T observations).
struct SmootherResult {
  std::vector<Eigen::VectorXd> means;        // m^s_t, T entries.
  std::vector<Eigen::MatrixXd> covariances;  // P^s_t, T entries.
  std::vector<Eigen::MatrixXd> gains;        // J_t, T-1 entries (t = 0..T-2).
};

// Returns the Moore-Penrose pseudo-inverse of `m` via SVD, zeroing singular
// values <= max(rows, cols) * epsilon * largest (NumPy/SciPy's default
// cutoff). Never fails; a zero matrix maps to zero.
Eigen::MatrixXd PseudoInverse(const Eigen::MatrixXd& m);

// Runs the Kalman filter over `observations` (T x m, one row per step, T >= 1).
// Fails with INVALID_ARGUMENT if the model is invalid, T == 0, the column
// count is not m, or an observation is not finite. Results may contain
// non-finite values only if the model's covariances are numerically extreme.
absl::StatusOr<FilterResult> Filter(const LinearGaussianModel& model,
                                    const Eigen::MatrixXd& observations);

// Runs the RTS smoother on the output of Filter() for the same model.
SmootherResult Smooth(const LinearGaussianModel& model,
                      const FilterResult& filtered);

// Returns the lag-one smoothed covariances V_t = Cov(x_t, x_{t-1} | z_0..T-1)
// = P^s_t J_{t-1}^T for t = 1..T-1; entry 0 is a zero matrix (unused).
std::vector<Eigen::MatrixXd> LagOneCovariances(const SmootherResult& smoothed);

// Runs exactly `n_iter` EM iterations from `initial` (no convergence test)
// and returns the fitted model. Each iteration filters and smooths with the
// current parameters, then re-estimates the variables selected in `em_vars`
// in pykalman's order (C, R, A, Q, mu0, Sigma0, b, d), all from that one
// E-step; Q divides by T-1, R and d by T. Sigma0 uses the new mu0 if mu0 is
// learned, else the fixed one. Fails with INVALID_ARGUMENT for the reasons
// Filter fails, T < 2 or n_iter < 0, and with INTERNAL if a parameter becomes
// non-finite (the message names the iteration).
absl::StatusOr<LinearGaussianModel> Em(const LinearGaussianModel& initial,
                                       const Eigen::MatrixXd& observations,
                                       int n_iter,
                                       const EmVars& em_vars = EmVars());

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_KALMAN_H_
