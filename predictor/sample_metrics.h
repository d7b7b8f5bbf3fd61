// Figures of a predictor's K samples per agent (issue 14; definitions in
// docs/metrics.md): best-of-K (minADE_K / minFDE_K) per agent and per window,
// the expected error of one sample, Trajectron++'s KDE-NLL, the spread of the
// samples, Social GAN's collision share, and where points land on a class
// image (e.g. a walkable mask). Every function takes points in one unit
// (pixels or metres); accumulate each unit separately. No LibTorch.
#ifndef DCM_PREDICTOR_SAMPLE_METRICS_H_
#define DCM_PREDICTOR_SAMPLE_METRICS_H_

#include <cstdint>
#include <map>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/geometry.h"
#include "predictor/metrics.h"

namespace dcm::predictor {

// Trajectron++'s log_pdf_lower_bound: KDE log-densities are clipped below at
// this value before averaging.
inline constexpr double kKdeLogPdfFloor = -20.0;

// A step's samples are degenerate for the KDE when their covariance's smaller
// eigenvalue is at most this fraction of the larger (or both are 0).
inline constexpr double kKdeDegenerateEigenRatio = 1e-9;

// Returns log p(x) for scipy.stats.gaussian_kde(points) with its default
// bandwidth: a Gaussian kernel per point, of covariance n^(-1/3) times the
// points' unbiased covariance (Scott's factor n^(-1/(d+4)) squared, d = 2),
// weights 1/n. Not clipped. Fails with FAILED_PRECONDITION if the points are
// degenerate (fewer than 3, or a covariance that kKdeDegenerateEigenRatio
// calls singular: identical or collinear points), where scipy raises; with
// INVALID_ARGUMENT if `x` or a point is not finite.
absl::StatusOr<double> GaussianKdeLogPdf(absl::Span<const Point2> points,
                                         Point2 x);

// Trajectron++'s KDE-NLL of one agent: per predicted step a Gaussian KDE of
// the K sample positions at that step, its log-density at the true position
// clipped below at kKdeLogPdfFloor, averaged over the steps and negated.
struct AgentKdeNll {
  // True if the samples are degenerate (GaussianKdeLogPdf) at some step;
  // Trajectron++ then reports NaN for the agent.
  bool degenerate = false;
  // The NLL; NaN when `degenerate`.
  double nll = 0.0;
  // The NLL with every degenerate step's log-density taken as the floor (the
  // limit of a kernel shrinking to a point that misses the truth): at most
  // -kKdeLogPdfFloor; equals `nll` when not degenerate.
  double nll_floored = 0.0;
};

// Returns the KDE-NLL of one agent: `samples[k]` is sample k of its future,
// `truth` the true future. Fails with INVALID_ARGUMENT if there are no
// samples, a sample's length differs from the truth's, the truth is empty, or
// a point is not finite.
absl::StatusOr<AgentKdeNll> ComputeKdeNll(absl::Span<const Trajectory> samples,
                                          absl::Span<const Point2> truth);

// Returns the spread of one agent's samples: the mean over the K samples of
// the distance of the sample's final point to the mean of the K final points
// (0 for K = 1). INVALID_ARGUMENT if there are no samples, one is empty or
// not finite.
absl::StatusOr<double> ComputeSpread(absl::Span<const Trajectory> samples);

// Means over the agents added to a SampleAccumulator.
struct SampleStats {
  int64_t agents = 0;
  // Fewest and most samples an agent had (a predictor may return fewer than
  // asked; deterministic ones return 1). 0 when agents == 0.
  int min_samples = 0;
  int max_samples = 0;
  // minADE_K / minFDE_K, the minimum over each agent's own samples
  // (Trajectron++; BestOfK::kPerAgent).
  DisplacementStats min_per_agent;
  // minADE_K / minFDE_K with one sample index per window (Social GAN's
  // evaluate_model.py; BestOfK::kPerWindow).
  DisplacementStats min_per_window;
  // The expected error of one sample: per agent the mean over its K samples
  // of each sample's ADE (FDE), then the mean over agents.
  DisplacementStats single_sample;
  // Mean KDE-NLL over the agents whose samples are never degenerate; NaN if
  // there are none.
  double kde_nll = 0.0;
  // Agents with a degenerate step (left out of kde_nll).
  int64_t kde_degenerate_agents = 0;
  // Mean over all agents of AgentKdeNll::nll_floored.
  double kde_nll_floored = 0.0;
  // Mean over agents of ComputeSpread.
  double spread = 0.0;
};

// Accumulates SampleStats over windows. Every trajectory added to one
// accumulator must have the same length P (the first window fixes it). A
// failed call leaves the accumulator unchanged. Not thread-safe; copyable.
class SampleAccumulator {
 public:
  // Adds every agent of one window. `samples[k][i]` is sample k for agent i
  // (truth `truths[i]`), as in DisplacementAccumulator::AddBestOfK. Fails with
  // INVALID_ARGUMENT if K == 0, a sample has a different number of agents than
  // `truths`, a length differs from P or a point is not finite. A window with
  // no agents adds nothing.
  absl::Status AddWindow(absl::Span<const std::vector<Trajectory>> samples,
                         absl::Span<const Trajectory> truths);

  // Returns the means; every mean is NaN (and the counts 0) when no agent
  // was added.
  SampleStats Stats() const;

 private:
  DisplacementAccumulator min_per_agent_;
  DisplacementAccumulator min_per_window_;
  double single_ade_sum_ = 0.0;
  double single_fde_sum_ = 0.0;
  double kde_nll_sum_ = 0.0;  // Over the non-degenerate agents.
  double kde_floored_sum_ = 0.0;
  int64_t kde_degenerate_ = 0;
  double spread_sum_ = 0.0;
  int min_samples_ = 0;
  int max_samples_ = 0;
};

// Pairs of agents of one window that come close (Social GAN's collision
// measure), counted over samples.
struct CollisionCounts {
  // (sample, pair of agents) combinations examined.
  int64_t pairs = 0;
  // Of those, the ones closer than the threshold at some step.
  int64_t colliding = 0;

  // Returns colliding / pairs, or NaN when pairs == 0.
  double share() const;
  CollisionCounts& operator+=(const CollisionCounts& other);
};

// Returns, for each sample k and each pair of agents (i, j), i < j, whether
// their positions at some step t are closer than `threshold` (strictly):
// ||samples[k][i][t] - samples[k][j][t]|| < threshold. Pass the truths as
// the one sample {truths} for the ground truth's share. A window with fewer
// than 2 agents gives no pairs. INVALID_ARGUMENT if `threshold` is not
// positive, K == 0, samples differ in their number of agents, two agents'
// lengths differ or a point is not finite.
absl::StatusOr<CollisionCounts> CountCollisions(
    absl::Span<const std::vector<Trajectory>> samples, double threshold);

// A per-pixel class image, e.g. a walkable mask: the class of pixel (column
// c, row r) is values[r * width + c].
struct ClassImage {
  int width = 0;
  int height = 0;
  std::vector<int> values;
};

// Points counted by the class of the pixel they fall on. A point (x, y) in
// pixels falls on the pixel whose centre is nearest: column floor(x + 0.5),
// row floor(y + 0.5) (the rounding of PatchSelection); a point whose pixel
// is not in the image is `outside` and has no class.
struct PointClassCounts {
  int64_t points = 0;   // Every point counted, inside or outside.
  int64_t outside = 0;  // Points whose pixel is outside the image.
  // Points inside the image by the class of their pixel.
  std::map<int, int64_t> by_class;

  int64_t inside() const { return points - outside; }
  // Returns the share of the inside points whose class is `value`, or NaN if
  // no point is inside.
  double InsideShare(int value) const;
  // Returns outside / points, or NaN if there are no points.
  double OutsideShare() const;
  PointClassCounts& operator+=(const PointClassCounts& other);
};

// Returns the counts of every point of every trajectory in `trajectories`
// (pixels) on `image`. INVALID_ARGUMENT if the image is empty or its values'
// size is not width * height, or a point is not finite.
absl::StatusOr<PointClassCounts> CountPointClasses(
    const ClassImage& image, absl::Span<const Trajectory> trajectories);

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_SAMPLE_METRICS_H_
