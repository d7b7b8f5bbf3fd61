#include "predictor/sample_metrics.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/status.h"

namespace dcm::predictor {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = 3.14159265358979323846;

absl::Status CheckFinite(absl::Span<const Point2> points, const char* what) {
  for (size_t t = 0; t < points.size(); ++t) {
    if (!IsFinite(points[t])) {
      return absl::InvalidArgumentError(
          absl::StrCat("non-finite ", what, " point at step ", t));
    }
  }
  return absl::OkStatus();
}

// Checks that every sample of one agent is finite and as long as `length`.
absl::Status CheckAgentSamples(absl::Span<const Trajectory> samples,
                               size_t length) {
  if (samples.empty())
    return absl::InvalidArgumentError("an agent needs K >= 1 samples");
  if (length == 0) return absl::InvalidArgumentError("empty trajectory");
  for (size_t k = 0; k < samples.size(); ++k) {
    if (samples[k].size() != length) {
      return absl::InvalidArgumentError(
          absl::StrCat("sample ", k, " has ", samples[k].size(),
                       " points, expected ", length));
    }
    RETURN_IF_ERROR(CheckFinite(samples[k], "sample"));
  }
  return absl::OkStatus();
}

// Returns log(sum_k exp(terms[k])) without overflow.
double LogSumExp(const std::vector<double>& terms) {
  const double top = *std::max_element(terms.begin(), terms.end());
  double sum = 0.0;
  for (double v : terms) sum += std::exp(v - top);
  return top + std::log(sum);
}

// Samples of agent i: column i of samples[k][i].
std::vector<Trajectory> AgentSamples(
    absl::Span<const std::vector<Trajectory>> samples, size_t i) {
  std::vector<Trajectory> agent;
  agent.reserve(samples.size());
  for (const std::vector<Trajectory>& sample : samples)
    agent.push_back(sample[i]);
  return agent;
}

}  // namespace

absl::StatusOr<double> GaussianKdeLogPdf(absl::Span<const Point2> points,
                                         Point2 x) {
  if (!IsFinite(x))
    return absl::InvalidArgumentError("non-finite KDE query point");
  RETURN_IF_ERROR(CheckFinite(points, "KDE"));
  const size_t n = points.size();
  if (n < 3) {
    return absl::FailedPreconditionError(absl::StrCat(
        "a 2-D Gaussian KDE needs >= 3 points for a non-singular covariance, "
        "got ",
        n));
  }
  Point2 mean;
  for (const Point2& p : points) mean = mean + p;
  mean = (1.0 / static_cast<double>(n)) * mean;
  // Unbiased covariance [[a, b], [b, c]] (np.cov as gaussian_kde uses it).
  double a = 0.0, b = 0.0, c = 0.0;
  for (const Point2& p : points) {
    const Point2 d = p - mean;
    a += d.x * d.x;
    b += d.x * d.y;
    c += d.y * d.y;
  }
  const double norm = 1.0 / static_cast<double>(n - 1);
  a *= norm;
  b *= norm;
  c *= norm;
  const double half_trace = 0.5 * (a + c);
  const double radius = std::hypot(0.5 * (a - c), b);
  const double largest = half_trace + radius;
  const double smallest = half_trace - radius;
  if (!(largest > 0.0) || smallest <= kKdeDegenerateEigenRatio * largest) {
    return absl::FailedPreconditionError(absl::StrCat(
        "singular KDE covariance (eigenvalues ", smallest, ", ", largest, ")"));
  }
  // Kernel covariance H = f^2 * cov with Scott's factor f = n^(-1/6).
  const double f2 = std::pow(static_cast<double>(n), -1.0 / 3.0);
  const double det_h = f2 * f2 * (a * c - b * b);
  // H^-1 = [[c, -b], [-b, a]] / det(cov) / f^2.
  const double inv_scale = 1.0 / (f2 * (a * c - b * b));
  std::vector<double> terms;
  terms.reserve(n);
  for (const Point2& p : points) {
    const Point2 d = x - p;
    const double q =
        inv_scale * (c * d.x * d.x - 2.0 * b * d.x * d.y + a * d.y * d.y);
    terms.push_back(-0.5 * q);
  }
  return LogSumExp(terms) - std::log(static_cast<double>(n)) -
         std::log(2.0 * kPi) - 0.5 * std::log(det_h);
}

absl::StatusOr<AgentKdeNll> ComputeKdeNll(absl::Span<const Trajectory> samples,
                                          absl::Span<const Point2> truth) {
  RETURN_IF_ERROR(CheckAgentSamples(samples, truth.size()));
  RETURN_IF_ERROR(CheckFinite(truth, "truth"));
  AgentKdeNll result;
  double sum = 0.0;
  std::vector<Point2> step(samples.size());
  for (size_t t = 0; t < truth.size(); ++t) {
    for (size_t k = 0; k < samples.size(); ++k) step[k] = samples[k][t];
    const absl::StatusOr<double> log_pdf = GaussianKdeLogPdf(step, truth[t]);
    if (log_pdf.ok()) {
      sum += std::max(*log_pdf, kKdeLogPdfFloor);
    } else if (log_pdf.status().code() ==
               absl::StatusCode::kFailedPrecondition) {
      result.degenerate = true;
      sum += kKdeLogPdfFloor;
    } else {
      return log_pdf.status();
    }
  }
  result.nll_floored = -sum / static_cast<double>(truth.size());
  result.nll = result.degenerate ? kNaN : result.nll_floored;
  return result;
}

absl::StatusOr<double> ComputeSpread(absl::Span<const Trajectory> samples) {
  if (samples.empty())
    return absl::InvalidArgumentError("spread needs K >= 1 samples");
  RETURN_IF_ERROR(CheckAgentSamples(samples, samples[0].size()));
  Point2 mean;
  for (const Trajectory& s : samples) mean = mean + s.back();
  mean = (1.0 / static_cast<double>(samples.size())) * mean;
  double sum = 0.0;
  for (const Trajectory& s : samples) sum += Distance(s.back(), mean);
  return sum / static_cast<double>(samples.size());
}

absl::Status SampleAccumulator::AddWindow(
    absl::Span<const std::vector<Trajectory>> samples,
    absl::Span<const Trajectory> truths) {
  // Work on copies and commit at the end, so a failure changes nothing.
  DisplacementAccumulator per_agent = min_per_agent_;
  DisplacementAccumulator per_window = min_per_window_;
  RETURN_IF_ERROR(per_agent.AddBestOfK(samples, truths, BestOfK::kPerAgent));
  RETURN_IF_ERROR(per_window.AddBestOfK(samples, truths, BestOfK::kPerWindow));
  // AddBestOfK has checked K >= 1, the agent counts, lengths and finiteness.
  double ade_sum = 0.0, fde_sum = 0.0, nll_sum = 0.0, floored_sum = 0.0,
         spread_sum = 0.0;
  int64_t degenerate = 0;
  const double k = static_cast<double>(samples.size());
  for (size_t i = 0; i < truths.size(); ++i) {
    const std::vector<Trajectory> agent = AgentSamples(samples, i);
    for (const Trajectory& sample : agent) {
      ASSIGN_OR_RETURN(const Displacement d,
                       ComputeDisplacement(sample, truths[i]));
      ade_sum += d.ade / k;
      fde_sum += d.fde / k;
    }
    ASSIGN_OR_RETURN(const AgentKdeNll nll, ComputeKdeNll(agent, truths[i]));
    if (nll.degenerate) {
      ++degenerate;
    } else {
      nll_sum += nll.nll;
    }
    floored_sum += nll.nll_floored;
    ASSIGN_OR_RETURN(const double spread, ComputeSpread(agent));
    spread_sum += spread;
  }
  if (truths.empty()) return absl::OkStatus();
  min_per_agent_ = per_agent;
  min_per_window_ = per_window;
  single_ade_sum_ += ade_sum;
  single_fde_sum_ += fde_sum;
  kde_nll_sum_ += nll_sum;
  kde_floored_sum_ += floored_sum;
  kde_degenerate_ += degenerate;
  spread_sum_ += spread_sum;
  const int num_samples = static_cast<int>(samples.size());
  min_samples_ =
      min_samples_ == 0 ? num_samples : std::min(min_samples_, num_samples);
  max_samples_ = std::max(max_samples_, num_samples);
  return absl::OkStatus();
}

SampleStats SampleAccumulator::Stats() const {
  SampleStats stats;
  stats.agents = min_per_agent_.count();
  stats.min_samples = min_samples_;
  stats.max_samples = max_samples_;
  stats.min_per_agent = min_per_agent_.Stats();
  stats.min_per_window = min_per_window_.Stats();
  stats.kde_degenerate_agents = kde_degenerate_;
  if (stats.agents == 0) {
    stats.single_sample = {kNaN, kNaN, 0};
    stats.kde_nll = stats.kde_nll_floored = stats.spread = kNaN;
    return stats;
  }
  const double n = static_cast<double>(stats.agents);
  stats.single_sample = {single_ade_sum_ / n, single_fde_sum_ / n,
                         stats.agents};
  const int64_t regular = stats.agents - kde_degenerate_;
  stats.kde_nll =
      regular > 0 ? kde_nll_sum_ / static_cast<double>(regular) : kNaN;
  stats.kde_nll_floored = kde_floored_sum_ / n;
  stats.spread = spread_sum_ / n;
  return stats;
}

double CollisionCounts::share() const {
  return pairs > 0 ? static_cast<double>(colliding) / pairs : kNaN;
}

CollisionCounts& CollisionCounts::operator+=(const CollisionCounts& other) {
  pairs += other.pairs;
  colliding += other.colliding;
  return *this;
}

absl::StatusOr<CollisionCounts> CountCollisions(
    absl::Span<const std::vector<Trajectory>> samples, double threshold) {
  if (!(threshold > 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("collision threshold must be > 0, got ", threshold));
  }
  if (samples.empty())
    return absl::InvalidArgumentError("collisions need K >= 1 samples");
  const size_t num_agents = samples[0].size();
  for (size_t k = 0; k < samples.size(); ++k) {
    if (samples[k].size() != num_agents) {
      return absl::InvalidArgumentError(
          absl::StrCat("sample ", k, " has ", samples[k].size(),
                       " agents, sample 0 has ", num_agents));
    }
    for (const Trajectory& t : samples[k]) {
      if (t.size() != samples[0][0].size()) {
        return absl::InvalidArgumentError(
            absl::StrCat("trajectories of ", t.size(), " and ",
                         samples[0][0].size(), " points in one window"));
      }
      RETURN_IF_ERROR(CheckFinite(t, "sample"));
    }
  }
  CollisionCounts counts;
  for (const std::vector<Trajectory>& sample : samples) {
    for (size_t i = 0; i < num_agents; ++i) {
      for (size_t j = i + 1; j < num_agents; ++j) {
        ++counts.pairs;
        for (size_t t = 0; t < sample[i].size(); ++t) {
          if (Distance(sample[i][t], sample[j][t]) < threshold) {
            ++counts.colliding;
            break;
          }
        }
      }
    }
  }
  return counts;
}

double PointClassCounts::InsideShare(int value) const {
  if (inside() == 0) return kNaN;
  const auto it = by_class.find(value);
  const int64_t n = it == by_class.end() ? 0 : it->second;
  return static_cast<double>(n) / static_cast<double>(inside());
}

double PointClassCounts::OutsideShare() const {
  return points > 0 ? static_cast<double>(outside) / points : kNaN;
}

PointClassCounts& PointClassCounts::operator+=(const PointClassCounts& other) {
  points += other.points;
  outside += other.outside;
  for (const auto& [value, n] : other.by_class) by_class[value] += n;
  return *this;
}

absl::StatusOr<PointClassCounts> CountPointClasses(
    const ClassImage& image, absl::Span<const Trajectory> trajectories) {
  if (image.width < 1 || image.height < 1 ||
      image.values.size() != static_cast<size_t>(image.width) *
                                 static_cast<size_t>(image.height)) {
    return absl::InvalidArgumentError(
        absl::StrCat("class image ", image.width, "x", image.height, " with ",
                     image.values.size(), " values"));
  }
  PointClassCounts counts;
  for (const Trajectory& t : trajectories) {
    RETURN_IF_ERROR(CheckFinite(t, "classified"));
    for (const Point2& p : t) {
      ++counts.points;
      const double col = std::floor(p.x + 0.5);
      const double row = std::floor(p.y + 0.5);
      if (col < 0 || row < 0 || col >= image.width || row >= image.height) {
        ++counts.outside;
        continue;
      }
      const size_t index =
          static_cast<size_t>(row) * image.width + static_cast<size_t>(col);
      ++counts.by_class[image.values[index]];
    }
  }
  return counts;
}

}  // namespace dcm::predictor
