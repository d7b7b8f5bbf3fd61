#include "predictor/sample_metrics.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"

namespace dcm::predictor {
namespace {

// Samples (0,0), (2,0), (0,2) and the query (1,1), worked by hand:
//   mean (2/3, 2/3); unbiased covariance (divide by n - 1 = 2)
//     S = [[4/3, -2/3], [-2/3, 4/3]], det S = 16/9 - 4/9 = 4/3,
//     S^-1 = [[1, 1/2], [1/2, 1]];
//   Scott's factor squared f^2 = 3^(-1/3) = 0.693361, kernel H = f^2 S,
//     det H = 3^(-2/3) * 4/3 = 0.640999809, H^-1 = 3^(1/3) S^-1;
//   d = x - x_k: (1,1), (-1,1), (1,-1); d^T S^-1 d = x^2 + y^2 + xy: 3, 1, 1;
//   log p = log((e^(-1.5 * 3^(1/3)) + 2 e^(-0.5 * 3^(1/3))) / 3)
//           - log(2 pi) - 0.5 log det H
//         = log((0.114970 + 2 * 0.486202) / 3) - 1.837877 + 0.222365
//         = -1.014874 - 1.837877 + 0.222365 = -2.630386
// (python3 -c "import math; c=3**(1/3); print(math.log((math.exp(-1.5*c)
//  + 2*math.exp(-0.5*c))/3) - math.log(2*math.pi)
//  - 0.5*math.log(3**(-2/3)*4/3))" prints -2.630385719429283.)
constexpr double kTriangleLogPdf = -2.630385719429283;
const std::vector<Point2> kTriangle = {{0, 0}, {2, 0}, {0, 2}};

TEST(GaussianKdeLogPdfTest, MatchesTheHandComputedScottBandwidthValue) {
  const absl::StatusOr<double> log_pdf = GaussianKdeLogPdf(kTriangle, {1, 1});
  ASSERT_TRUE(log_pdf.ok()) << log_pdf.status();
  EXPECT_NEAR(*log_pdf, kTriangleLogPdf, 1e-12);
}

TEST(GaussianKdeLogPdfTest, ShiftingEverythingKeepsTheDensity) {
  const std::vector<Point2> shifted = {{100, -50}, {102, -50}, {100, -48}};
  const absl::StatusOr<double> log_pdf = GaussianKdeLogPdf(shifted, {101, -49});
  ASSERT_TRUE(log_pdf.ok()) << log_pdf.status();
  EXPECT_NEAR(*log_pdf, kTriangleLogPdf, 1e-9);
}

TEST(GaussianKdeLogPdfTest, DegenerateSamplesAreAFailedPrecondition) {
  const Point2 x = {1, 1};
  for (const std::vector<Point2>& points : std::vector<std::vector<Point2>>{
           {{0, 0}},                         // K = 1.
           {{0, 0}, {2, 2}},                 // K = 2: rank 1 at most.
           {{3, 3}, {3, 3}, {3, 3}},         // Identical.
           {{0, 0}, {1, 1}, {3, 3}},         // Collinear.
           {{0, 0}, {1, 1e-12}, {2, 0}}}) {  // Collinear up to 1e-12.
    EXPECT_EQ(GaussianKdeLogPdf(points, x).status().code(),
              absl::StatusCode::kFailedPrecondition)
        << points.size() << " points, first (" << points[0].x << ", "
        << points[0].y << ")";
  }
  EXPECT_EQ(GaussianKdeLogPdf(kTriangle, {NAN, 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ComputeKdeNllTest, AveragesClippedStepsAndFloorsDegenerateOnes) {
  // Step 0: the triangle and the truth (1,1): log p = -2.630386.
  // Step 1: the triangle and a far truth (20,20): log p is about -782
  // (d^T S^-1 d = 1084 for the nearest kernel), clipped to -20.
  // NLL = -(-2.630386 - 20) / 2 = 11.315193.
  const std::vector<Trajectory> samples = {
      {{0, 0}, {0, 0}}, {{2, 0}, {2, 0}}, {{0, 2}, {0, 2}}};
  const absl::StatusOr<AgentKdeNll> nll =
      ComputeKdeNll(samples, Trajectory{{1, 1}, {20, 20}});
  ASSERT_TRUE(nll.ok()) << nll.status();
  EXPECT_FALSE(nll->degenerate);
  EXPECT_NEAR(nll->nll, (-kTriangleLogPdf + 20.0) / 2, 1e-12);
  EXPECT_DOUBLE_EQ(nll->nll_floored, nll->nll);

  // The same step 0, and at step 1 all three samples at one point: Trajectron++
  // would report NaN; the floored NLL counts step 1 at the floor.
  const std::vector<Trajectory> collapsing = {
      {{0, 0}, {5, 5}}, {{2, 0}, {5, 5}}, {{0, 2}, {5, 5}}};
  const absl::StatusOr<AgentKdeNll> degenerate =
      ComputeKdeNll(collapsing, Trajectory{{1, 1}, {5, 5}});
  ASSERT_TRUE(degenerate.ok()) << degenerate.status();
  EXPECT_TRUE(degenerate->degenerate);
  EXPECT_TRUE(std::isnan(degenerate->nll));
  EXPECT_NEAR(degenerate->nll_floored, (-kTriangleLogPdf + 20.0) / 2, 1e-12);

  EXPECT_EQ(ComputeKdeNll(samples, Trajectory{{1, 1}}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeKdeNll({}, Trajectory{{1, 1}}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ComputeSpreadTest, MeanDistanceOfFinalPointsToTheirMean) {
  // Finals (2,0) and (0,4): mean (1,2), both sqrt(1 + 4) = sqrt(5) away.
  const std::vector<Trajectory> two = {{{9, 9}, {2, 0}}, {{9, 9}, {0, 4}}};
  const absl::StatusOr<double> spread = ComputeSpread(two);
  ASSERT_TRUE(spread.ok()) << spread.status();
  EXPECT_DOUBLE_EQ(*spread, std::sqrt(5.0));
  // Finals (0,0), (3,0), (0,3), (3,3): mean (1.5,1.5), each 1.5 sqrt(2) away.
  const std::vector<Trajectory> square = {
      {{0, 0}}, {{3, 0}}, {{0, 3}}, {{3, 3}}};
  EXPECT_DOUBLE_EQ(*ComputeSpread(square), 1.5 * std::sqrt(2.0));
  EXPECT_DOUBLE_EQ(*ComputeSpread(std::vector<Trajectory>{{{4, 4}}}), 0.0);
  EXPECT_EQ(ComputeSpread({}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(SampleAccumulatorTest, OneWindowOfTwoAgentsAndTwoSamples) {
  // P = 2. samples[k][i]:
  //   agent 0 (truth at the origin): sample 0 errors 1, 2 (ADE 1.5, FDE 2),
  //                                  sample 1 errors 0, 4 (ADE 2, FDE 4);
  //   agent 1 (truth at (10,0)):     sample 0 errors 3, 3 (ADE 3, FDE 3),
  //                                  sample 1 errors 1, 1 (ADE 1, FDE 1).
  const std::vector<std::vector<Trajectory>> samples = {
      {{{1, 0}, {2, 0}}, {{10, 3}, {10, 3}}},
      {{{0, 0}, {0, 4}}, {{10, 1}, {10, 1}}}};
  const std::vector<Trajectory> truths = {{{0, 0}, {0, 0}}, {{10, 0}, {10, 0}}};
  SampleAccumulator acc;
  ASSERT_TRUE(acc.AddWindow(samples, truths).ok());
  const SampleStats s = acc.Stats();
  EXPECT_EQ(s.agents, 2);
  EXPECT_EQ(s.min_samples, 2);
  EXPECT_EQ(s.max_samples, 2);
  // Per agent: ADE min(1.5, 2) and min(3, 1); FDE min(2, 4) and min(3, 1).
  EXPECT_DOUBLE_EQ(s.min_per_agent.ade, (1.5 + 1.0) / 2);
  EXPECT_DOUBLE_EQ(s.min_per_agent.fde, (2.0 + 1.0) / 2);
  // Per window: ADE sums 1.5 + 3 = 4.5 (sample 0) and 2 + 1 = 3 (sample 1);
  // FDE sums 2 + 3 = 5 and 4 + 1 = 5.
  EXPECT_DOUBLE_EQ(s.min_per_window.ade, 3.0 / 2);
  EXPECT_DOUBLE_EQ(s.min_per_window.fde, 5.0 / 2);
  // One sample: agent 0 (1.5 + 2) / 2, agent 1 (3 + 1) / 2; FDE (2 + 4) / 2
  // and (3 + 1) / 2.
  EXPECT_DOUBLE_EQ(s.single_sample.ade, (1.75 + 2.0) / 2);
  EXPECT_DOUBLE_EQ(s.single_sample.fde, (3.0 + 2.0) / 2);
  EXPECT_EQ(s.single_sample.count, 2);
  // Finals: agent 0 (2,0), (0,4): sqrt(5) from (1,2); agent 1 (10,3), (10,1):
  // 1 from (10,2).
  EXPECT_DOUBLE_EQ(s.spread, (std::sqrt(5.0) + 1.0) / 2);
  // K = 2 is always degenerate for a 2-D KDE.
  EXPECT_EQ(s.kde_degenerate_agents, 2);
  EXPECT_TRUE(std::isnan(s.kde_nll));
  EXPECT_DOUBLE_EQ(s.kde_nll_floored, 20.0);
}

TEST(SampleAccumulatorTest, OneSampleIsItsOwnBestAndHasNoSpread) {
  // A deterministic predictor: errors 3 and 5 (ADE 4, FDE 5).
  const std::vector<std::vector<Trajectory>> samples = {{{{3, 0}, {0, 5}}}};
  const std::vector<Trajectory> truths = {{{0, 0}, {0, 0}}};
  SampleAccumulator acc;
  ASSERT_TRUE(acc.AddWindow(samples, truths).ok());
  const SampleStats s = acc.Stats();
  EXPECT_EQ(s.min_samples, 1);
  for (const DisplacementStats& d :
       {s.min_per_agent, s.min_per_window, s.single_sample}) {
    EXPECT_DOUBLE_EQ(d.ade, 4.0);
    EXPECT_DOUBLE_EQ(d.fde, 5.0);
  }
  EXPECT_DOUBLE_EQ(s.spread, 0.0);
  EXPECT_EQ(s.kde_degenerate_agents, 1);
  EXPECT_TRUE(std::isnan(s.kde_nll));
  EXPECT_DOUBLE_EQ(s.kde_nll_floored, 20.0);
}

TEST(SampleAccumulatorTest, KdeNllLeavesDegenerateAgentsOutAndCountsThem) {
  // Window 1: one agent, P = 1, the triangle around the truth (1,1):
  //   NLL 2.630386. Window 2: three identical samples: degenerate.
  SampleAccumulator acc;
  ASSERT_TRUE(acc.AddWindow(
                     std::vector<std::vector<Trajectory>>{
                         {{{0, 0}}}, {{{2, 0}}}, {{{0, 2}}}},
                     std::vector<Trajectory>{{{1, 1}}})
                  .ok());
  ASSERT_TRUE(acc.AddWindow(
                     std::vector<std::vector<Trajectory>>{
                         {{{7, 7}}}, {{{7, 7}}}, {{{7, 7}}}},
                     std::vector<Trajectory>{{{6, 7}}})
                  .ok());
  const SampleStats s = acc.Stats();
  EXPECT_EQ(s.agents, 2);
  EXPECT_EQ(s.kde_degenerate_agents, 1);
  EXPECT_NEAR(s.kde_nll, -kTriangleLogPdf, 1e-12);
  EXPECT_NEAR(s.kde_nll_floored, (-kTriangleLogPdf + 20.0) / 2, 1e-12);
}

TEST(SampleAccumulatorTest, RejectsBadWindowsAndStaysUnchanged) {
  SampleAccumulator acc;
  EXPECT_TRUE(std::isnan(acc.Stats().kde_nll_floored));
  EXPECT_EQ(acc.Stats().agents, 0);
  ASSERT_TRUE(acc.AddWindow(std::vector<std::vector<Trajectory>>{{{{1, 0}}}},
                            std::vector<Trajectory>{{{0, 0}}})
                  .ok());
  // No samples; a sample missing an agent; another horizon; a NaN.
  EXPECT_EQ(acc.AddWindow({}, std::vector<Trajectory>{{{0, 0}}}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(acc.AddWindow(std::vector<std::vector<Trajectory>>{{}},
                          std::vector<Trajectory>{{{0, 0}}})
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      acc.AddWindow(std::vector<std::vector<Trajectory>>{{{{1, 0}, {1, 0}}}},
                    std::vector<Trajectory>{{{0, 0}, {0, 0}}})
          .code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(acc.AddWindow(std::vector<std::vector<Trajectory>>{{{{NAN, 0}}}},
                          std::vector<Trajectory>{{{0, 0}}})
                .code(),
            absl::StatusCode::kInvalidArgument);
  const SampleStats s = acc.Stats();
  EXPECT_EQ(s.agents, 1);
  EXPECT_DOUBLE_EQ(s.single_sample.ade, 1.0);
  EXPECT_EQ(s.kde_degenerate_agents, 1);
}

TEST(CountCollisionsTest, CountsSamplePairsCloserThanTheThresholdAtAnyStep) {
  // Three agents, two samples, P = 2, threshold 0.1:
  //   sample 0: A-B are 0.05 apart at step 1 (collide); C is far from both.
  //   sample 1: A-B are exactly 0.1 apart at step 0 (not < 0.1) and far at
  //             step 1; A-C are 0.09 apart at step 0 (collide); B-C are
  //             sqrt(0.1^2 + 0.09^2) = 0.135 then sqrt(8) apart.
  // 2 colliding of 2 samples x 3 pairs.
  const std::vector<std::vector<Trajectory>> samples = {
      {{{0, 0}, {1, 0}}, {{0, 1}, {1, 0.05}}, {{5, 5}, {5, 5}}},
      {{{0, 0}, {0, 0}}, {{0.1, 0}, {1, 1}}, {{0, 0.09}, {3, 3}}}};
  const absl::StatusOr<CollisionCounts> counts = CountCollisions(samples, 0.1);
  ASSERT_TRUE(counts.ok()) << counts.status();
  EXPECT_EQ(counts->pairs, 6);
  EXPECT_EQ(counts->colliding, 2);
  EXPECT_DOUBLE_EQ(counts->share(), 2.0 / 6);

  // One agent: no pairs, share undefined.
  const absl::StatusOr<CollisionCounts> alone =
      CountCollisions(std::vector<std::vector<Trajectory>>{{{{0, 0}}}}, 0.1);
  ASSERT_TRUE(alone.ok());
  EXPECT_EQ(alone->pairs, 0);
  EXPECT_TRUE(std::isnan(alone->share()));

  CollisionCounts total = *counts;
  total += *alone;
  total += *counts;
  EXPECT_EQ(total.pairs, 12);
  EXPECT_EQ(total.colliding, 4);

  EXPECT_EQ(CountCollisions(samples, 0.0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CountCollisions({}, 0.1).status().code(),
            absl::StatusCode::kInvalidArgument);
  const std::vector<std::vector<Trajectory>> ragged = {{{{0, 0}}, {{1, 1}}},
                                                       {{{0, 0}}}};
  EXPECT_EQ(CountCollisions(ragged, 0.1).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(CountPointClassesTest, RoundsToTheNearestPixelAndCountsOutsideApart) {
  // 3 x 2 image, rows:  0 1 2
  //                     1 1 0
  const ClassImage image = {3, 2, {0, 1, 2, 1, 1, 0}};
  // (0.4, 0.4) -> pixel (0,0): class 0. (0.5, 0) -> column floor(1.0) = 1:
  // class 1. (2.49, 1.2) -> (2,1): class 0. (-0.4, 0) -> column floor(0.1) =
  // 0: class 0. (-0.6, 0) -> column -1, (1, 1.5) -> row 2, (3, 0) -> column 3:
  // outside.
  const std::vector<Trajectory> trajectories = {
      {{0.4, 0.4}, {0.5, 0}, {2.49, 1.2}},
      {{-0.4, 0}, {-0.6, 0}, {1, 1.5}, {3, 0}}};
  const absl::StatusOr<PointClassCounts> counts =
      CountPointClasses(image, trajectories);
  ASSERT_TRUE(counts.ok()) << counts.status();
  EXPECT_EQ(counts->points, 7);
  EXPECT_EQ(counts->outside, 3);
  EXPECT_EQ(counts->inside(), 4);
  EXPECT_DOUBLE_EQ(counts->InsideShare(0), 3.0 / 4);
  EXPECT_DOUBLE_EQ(counts->InsideShare(1), 1.0 / 4);
  EXPECT_DOUBLE_EQ(counts->InsideShare(2), 0.0);
  EXPECT_DOUBLE_EQ(counts->OutsideShare(), 3.0 / 7);

  PointClassCounts total = *counts;
  total += *counts;
  EXPECT_EQ(total.points, 14);
  EXPECT_EQ(total.by_class.at(0), 6);
  EXPECT_DOUBLE_EQ(total.InsideShare(0), 3.0 / 4);

  const PointClassCounts none;
  EXPECT_TRUE(std::isnan(none.InsideShare(0)));
  EXPECT_TRUE(std::isnan(none.OutsideShare()));
  EXPECT_EQ(CountPointClasses({3, 2, {0, 1}}, trajectories).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CountPointClasses(image, {{{NAN, 0}}}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dcm::predictor
