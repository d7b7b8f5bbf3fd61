#include "predictor/metrics.h"

#include <algorithm>
#include <cstddef>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/status.h"

namespace dcm::predictor {
namespace {

// Un-normalised errors of one agent: the sum of its P step errors and its
// last-step error.
struct RawError {
  double step_sum = 0.0;
  double final = 0.0;
};

// Returns the raw errors of `prediction` against `truth`. `required_length`
// is the accumulator's P, or 0 if any nonzero length is acceptable.
absl::StatusOr<RawError> ComputeRawError(absl::Span<const Point2> prediction,
                                         absl::Span<const Point2> truth,
                                         int required_length) {
  if (prediction.size() != truth.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("prediction has ", prediction.size(),
                     " points but truth has ", truth.size()));
  }
  if (truth.empty()) return absl::InvalidArgumentError("empty trajectory");
  if (required_length > 0 &&
      truth.size() != static_cast<size_t>(required_length)) {
    return absl::InvalidArgumentError(
        absl::StrCat("trajectory has ", truth.size(), " points, expected ",
                     required_length));
  }
  RawError error;
  for (size_t t = 0; t < truth.size(); ++t) {
    if (!IsFinite(prediction[t]) || !IsFinite(truth[t])) {
      return absl::InvalidArgumentError(
          absl::StrCat("non-finite point at step ", t));
    }
    error.step_sum += Distance(prediction[t], truth[t]);
  }
  error.final = Distance(prediction.back(), truth.back());
  return error;
}

}  // namespace

absl::StatusOr<Displacement> ComputeDisplacement(
    absl::Span<const Point2> prediction, absl::Span<const Point2> truth) {
  ASSIGN_OR_RETURN(const RawError raw, ComputeRawError(prediction, truth, 0));
  return Displacement{raw.step_sum / static_cast<double>(truth.size()),
                      raw.final};
}

absl::Status DisplacementAccumulator::Add(absl::Span<const Point2> prediction,
                                          absl::Span<const Point2> truth) {
  ASSIGN_OR_RETURN(const RawError raw,
                   ComputeRawError(prediction, truth, horizon_));
  horizon_ = static_cast<int>(truth.size());
  step_error_sum_ += raw.step_sum;
  final_error_sum_ += raw.final;
  ++count_;
  return absl::OkStatus();
}

absl::Status DisplacementAccumulator::AddBestOfK(
    absl::Span<const std::vector<Trajectory>> samples,
    absl::Span<const Trajectory> truths, BestOfK mode) {
  if (samples.empty())
    return absl::InvalidArgumentError("best-of-K needs K >= 1 samples");
  const size_t num_agents = truths.size();
  if (num_agents == 0) return absl::OkStatus();
  const int horizon =
      horizon_ > 0 ? horizon_ : static_cast<int>(truths[0].size());

  // raw[k][i]: errors of sample k for agent i. Everything is validated before
  // anything is accumulated.
  std::vector<std::vector<RawError>> raw(samples.size());
  for (size_t k = 0; k < samples.size(); ++k) {
    if (samples[k].size() != num_agents) {
      return absl::InvalidArgumentError(
          absl::StrCat("sample ", k, " has ", samples[k].size(),
                       " agents, truth has ", num_agents));
    }
    for (size_t i = 0; i < num_agents; ++i) {
      ASSIGN_OR_RETURN(RawError error,
                       ComputeRawError(samples[k][i], truths[i], horizon));
      raw[k].push_back(error);
    }
  }

  double step_sum = 0.0;
  double final_sum = 0.0;
  if (mode == BestOfK::kPerAgent) {
    for (size_t i = 0; i < num_agents; ++i) {
      double best_step = std::numeric_limits<double>::infinity();
      double best_final = std::numeric_limits<double>::infinity();
      for (const std::vector<RawError>& sample : raw) {
        best_step = std::min(best_step, sample[i].step_sum);
        best_final = std::min(best_final, sample[i].final);
      }
      step_sum += best_step;
      final_sum += best_final;
    }
  } else {
    step_sum = std::numeric_limits<double>::infinity();
    final_sum = std::numeric_limits<double>::infinity();
    for (const std::vector<RawError>& sample : raw) {
      double sample_step = 0.0;
      double sample_final = 0.0;
      for (const RawError& error : sample) {
        sample_step += error.step_sum;
        sample_final += error.final;
      }
      step_sum = std::min(step_sum, sample_step);
      final_sum = std::min(final_sum, sample_final);
    }
  }
  horizon_ = horizon;
  step_error_sum_ += step_sum;
  final_error_sum_ += final_sum;
  count_ += static_cast<int64_t>(num_agents);
  return absl::OkStatus();
}

DisplacementStats DisplacementAccumulator::Stats() const {
  if (count_ == 0) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return {nan, nan, 0};
  }
  const double n = static_cast<double>(count_);
  return {step_error_sum_ / (n * horizon_), final_error_sum_ / n, count_};
}

}  // namespace dcm::predictor
