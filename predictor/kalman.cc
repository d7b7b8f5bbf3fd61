#include "predictor/kalman.h"

#include <Eigen/SVD>
#include <algorithm>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/status.h"

// Equation references (§n) are to shared/docs/KALMAN_EM.md.

namespace dcm::predictor {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

absl::Status CheckShape(const char* name, const MatrixXd& m, int rows,
                        int cols) {
  if (m.rows() != rows || m.cols() != cols) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, " is ", m.rows(), "x", m.cols(), ", expected ", rows, "x", cols));
  }
  if (!m.allFinite())
    return absl::InvalidArgumentError(absl::StrCat(name, " is not finite"));
  return absl::OkStatus();
}

// The M-step (§4): re-estimates the variables in `vars` from one E-step.
// Variables not learned keep their value in `current`, which is also the
// "given" value pykalman uses in the formulas.
LinearGaussianModel MaximizationStep(const LinearGaussianModel& current,
                                     const MatrixXd& z, const SmootherResult& s,
                                     const std::vector<MatrixXd>& v,
                                     const EmVars& vars) {
  const int num_steps = static_cast<int>(z.rows());
  const int n = current.state_dim();
  const int m = current.obs_dim();
  const std::vector<VectorXd>& mean = s.means;
  const std::vector<MatrixXd>& cov = s.covariances;
  // The offsets entering the formulas are the current (pre-update) ones.
  const VectorXd& b = current.transition_offset;
  const VectorXd& d = current.observation_offset;
  LinearGaussianModel next = current;

  if (vars.observation_matrix) {
    MatrixXd cross = MatrixXd::Zero(m, n);
    MatrixXd second_moment = MatrixXd::Zero(n, n);
    for (int t = 0; t < num_steps; ++t) {
      cross += (z.row(t).transpose() - d) * mean[t].transpose();
      second_moment += cov[t] + mean[t] * mean[t].transpose();
    }
    next.observation_matrix = cross * PseudoInverse(second_moment);
  }
  const MatrixXd& c = next.observation_matrix;

  if (vars.observation_covariance) {
    MatrixXd r = MatrixXd::Zero(m, m);
    for (int t = 0; t < num_steps; ++t) {
      const VectorXd residual = z.row(t).transpose() - c * mean[t] - d;
      r += residual * residual.transpose() + c * cov[t] * c.transpose();
    }
    next.observation_covariance = r / static_cast<double>(num_steps);
  }

  if (vars.transition_matrix) {
    MatrixXd cross = MatrixXd::Zero(n, n);
    MatrixXd second_moment = MatrixXd::Zero(n, n);
    for (int t = 1; t < num_steps; ++t) {
      cross += v[t] + mean[t] * mean[t - 1].transpose() -
               b * mean[t - 1].transpose();
      second_moment += cov[t - 1] + mean[t - 1] * mean[t - 1].transpose();
    }
    next.transition_matrix = cross * PseudoInverse(second_moment);
  }
  const MatrixXd& a = next.transition_matrix;

  if (vars.transition_covariance) {
    MatrixXd q = MatrixXd::Zero(n, n);
    for (int t = 0; t + 1 < num_steps; ++t) {
      const VectorXd error = mean[t + 1] - a * mean[t] - b;
      const MatrixXd v_a = v[t + 1] * a.transpose();
      q += error * error.transpose() + a * cov[t] * a.transpose() + cov[t + 1] -
           v_a - v_a.transpose();
    }
    next.transition_covariance = q / static_cast<double>(num_steps - 1);
  }

  if (vars.initial_state_mean) next.initial_state_mean = mean[0];

  if (vars.initial_state_covariance) {
    // P^s_0 + (m^s_0 - mu0)(m^s_0 - mu0)^T, written as pykalman expands it.
    const VectorXd& mu0 = next.initial_state_mean;
    next.initial_state_covariance =
        cov[0] + mean[0] * mean[0].transpose() - mu0 * mean[0].transpose() -
        mean[0] * mu0.transpose() + mu0 * mu0.transpose();
  }

  if (vars.transition_offset) {
    VectorXd sum = VectorXd::Zero(n);
    for (int t = 1; t < num_steps; ++t) sum += mean[t] - a * mean[t - 1];
    next.transition_offset = sum / static_cast<double>(num_steps - 1);
  }

  if (vars.observation_offset) {
    VectorXd sum = VectorXd::Zero(m);
    for (int t = 0; t < num_steps; ++t)
      sum += z.row(t).transpose() - c * mean[t];
    next.observation_offset = sum / static_cast<double>(num_steps);
  }
  return next;
}

}  // namespace

LinearGaussianModel LinearGaussianModel::Default(int state_dim, int obs_dim) {
  LinearGaussianModel model;
  model.transition_matrix = MatrixXd::Identity(state_dim, state_dim);
  model.transition_offset = VectorXd::Zero(state_dim);
  model.transition_covariance = MatrixXd::Identity(state_dim, state_dim);
  model.observation_matrix = MatrixXd::Identity(obs_dim, state_dim);
  model.observation_offset = VectorXd::Zero(obs_dim);
  model.observation_covariance = MatrixXd::Identity(obs_dim, obs_dim);
  model.initial_state_mean = VectorXd::Zero(state_dim);
  model.initial_state_covariance = MatrixXd::Identity(state_dim, state_dim);
  return model;
}

absl::Status LinearGaussianModel::Validate() const {
  const int n = state_dim();
  const int m = obs_dim();
  if (n < 1 || m < 1) return absl::InvalidArgumentError("empty model");
  RETURN_IF_ERROR(CheckShape("transition_matrix", transition_matrix, n, n));
  RETURN_IF_ERROR(CheckShape("transition_offset", transition_offset, n, 1));
  RETURN_IF_ERROR(
      CheckShape("transition_covariance", transition_covariance, n, n));
  RETURN_IF_ERROR(CheckShape("observation_matrix", observation_matrix, m, n));
  RETURN_IF_ERROR(CheckShape("observation_offset", observation_offset, m, 1));
  RETURN_IF_ERROR(
      CheckShape("observation_covariance", observation_covariance, m, m));
  RETURN_IF_ERROR(CheckShape("initial_state_mean", initial_state_mean, n, 1));
  RETURN_IF_ERROR(
      CheckShape("initial_state_covariance", initial_state_covariance, n, n));
  return absl::OkStatus();
}

EmVars EmVars::All() {
  EmVars vars;
  vars.transition_matrix = vars.observation_matrix = true;
  vars.transition_offset = vars.observation_offset = true;
  return vars;
}

MatrixXd PseudoInverse(const MatrixXd& m) {
  if (m.size() == 0) return MatrixXd(m.cols(), m.rows());
  const Eigen::JacobiSVD<MatrixXd> svd(
      m, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const VectorXd& sigma = svd.singularValues();
  const double cutoff = static_cast<double>(std::max(m.rows(), m.cols())) *
                        std::numeric_limits<double>::epsilon() * sigma(0);
  VectorXd inverse_sigma = VectorXd::Zero(sigma.size());
  for (int i = 0; i < sigma.size(); ++i) {
    if (sigma(i) > cutoff) inverse_sigma(i) = 1.0 / sigma(i);
  }
  return svd.matrixV() * inverse_sigma.asDiagonal() * svd.matrixU().transpose();
}

absl::StatusOr<FilterResult> Filter(const LinearGaussianModel& model,
                                    const MatrixXd& observations) {
  RETURN_IF_ERROR(model.Validate());
  if (observations.rows() == 0)
    return absl::InvalidArgumentError("no observations");
  if (observations.cols() != model.obs_dim()) {
    return absl::InvalidArgumentError(
        absl::StrCat("observations have ", observations.cols(),
                     " columns, model has ", model.obs_dim()));
  }
  if (!observations.allFinite())
    return absl::InvalidArgumentError("non-finite observation");

  const MatrixXd& a = model.transition_matrix;
  const MatrixXd& c = model.observation_matrix;
  FilterResult out;
  for (int t = 0; t < observations.rows(); ++t) {
    // Predict (§2): t = 0 uses the prior, with no transition.
    VectorXd predicted_mean;
    MatrixXd predicted_cov;
    if (t == 0) {
      predicted_mean = model.initial_state_mean;
      predicted_cov = model.initial_state_covariance;
    } else {
      predicted_mean = a * out.filtered_means.back() + model.transition_offset;
      predicted_cov = a * out.filtered_covariances.back() * a.transpose() +
                      model.transition_covariance;
    }
    // Correct: no symmetrisation, no Joseph form, as pykalman.
    const MatrixXd innovation_cov =
        c * predicted_cov * c.transpose() + model.observation_covariance;
    const MatrixXd gain =
        predicted_cov * c.transpose() * PseudoInverse(innovation_cov);
    const VectorXd innovation = observations.row(t).transpose() -
                                c * predicted_mean - model.observation_offset;
    out.filtered_means.push_back(predicted_mean + gain * innovation);
    out.filtered_covariances.push_back(predicted_cov -
                                       gain * c * predicted_cov);
    out.predicted_means.push_back(std::move(predicted_mean));
    out.predicted_covariances.push_back(std::move(predicted_cov));
    out.gains.push_back(gain);
  }
  return out;
}

SmootherResult Smooth(const LinearGaussianModel& model,
                      const FilterResult& filtered) {
  const int num_steps = static_cast<int>(filtered.filtered_means.size());
  SmootherResult out;
  out.means.resize(num_steps);
  out.covariances.resize(num_steps);
  out.gains.resize(std::max(num_steps - 1, 0));
  if (num_steps == 0) return out;
  out.means.back() = filtered.filtered_means.back();
  out.covariances.back() = filtered.filtered_covariances.back();
  const MatrixXd& a = model.transition_matrix;
  for (int t = num_steps - 2; t >= 0; --t) {  // §3
    const MatrixXd& p = filtered.filtered_covariances[t];
    const MatrixXd& next_predicted_cov = filtered.predicted_covariances[t + 1];
    const MatrixXd j = p * a.transpose() * PseudoInverse(next_predicted_cov);
    out.means[t] = filtered.filtered_means[t] +
                   j * (out.means[t + 1] - filtered.predicted_means[t + 1]);
    out.covariances[t] =
        p + j * (out.covariances[t + 1] - next_predicted_cov) * j.transpose();
    out.gains[t] = j;
  }
  return out;
}

std::vector<MatrixXd> LagOneCovariances(const SmootherResult& smoothed) {
  std::vector<MatrixXd> v;
  const int num_steps = static_cast<int>(smoothed.covariances.size());
  if (num_steps == 0) return v;
  const int n = static_cast<int>(smoothed.covariances[0].rows());
  v.push_back(MatrixXd::Zero(n, n));
  for (int t = 1; t < num_steps; ++t) {
    v.push_back(smoothed.covariances[t] * smoothed.gains[t - 1].transpose());
  }
  return v;
}

absl::StatusOr<LinearGaussianModel> Em(const LinearGaussianModel& initial,
                                       const MatrixXd& observations, int n_iter,
                                       const EmVars& em_vars) {
  if (n_iter < 0)
    return absl::InvalidArgumentError(absl::StrCat("n_iter ", n_iter, " < 0"));
  if (observations.rows() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "EM needs at least 2 time steps, got ", observations.rows()));
  }
  RETURN_IF_ERROR(initial.Validate());
  LinearGaussianModel model = initial;
  for (int iter = 0; iter < n_iter; ++iter) {  // §5
    // Only the first call can fail: later models passed Validate() below.
    ASSIGN_OR_RETURN(const FilterResult filtered, Filter(model, observations));
    const SmootherResult smoothed = Smooth(model, filtered);
    model = MaximizationStep(model, observations, smoothed,
                             LagOneCovariances(smoothed), em_vars);
    if (!model.Validate().ok()) {
      return absl::InternalError(absl::StrCat(
          "EM produced non-finite parameters at iteration ", iter + 1));
    }
  }
  return model;
}

}  // namespace dcm::predictor
