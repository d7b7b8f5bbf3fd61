#include "predictor/metrics.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"

namespace dcm::predictor {
namespace {

TEST(ComputeDisplacementTest, AveragesStepErrorsAndTakesTheLastOne) {
  // Step errors: |(3,4)| = 5, 0, |(1,0)| = 1 -> ADE 6/3 = 2, FDE 1.
  const Trajectory prediction = {{3, 4}, {1, 1}, {2, 0}};
  const Trajectory truth = {{0, 0}, {1, 1}, {1, 0}};
  const absl::StatusOr<Displacement> d = ComputeDisplacement(prediction, truth);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_DOUBLE_EQ(d->ade, 2.0);
  EXPECT_DOUBLE_EQ(d->fde, 1.0);
}

TEST(ComputeDisplacementTest, RejectsMismatchedEmptyAndNonFinite) {
  EXPECT_EQ(ComputeDisplacement(Trajectory{{0, 0}}, Trajectory{{0, 0}, {1, 1}})
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeDisplacement(Trajectory{}, Trajectory{}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeDisplacement(Trajectory{{NAN, 0}}, Trajectory{{0, 0}})
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(DisplacementAccumulatorTest, NormalisesByAgentsTimesSteps) {
  DisplacementAccumulator acc;
  // Agent 1: step errors 5, 0. Agent 2: step errors 1, 3.
  ASSERT_TRUE(
      acc.Add(Trajectory{{3, 4}, {0, 0}}, Trajectory{{0, 0}, {0, 0}}).ok());
  ASSERT_TRUE(
      acc.Add(Trajectory{{1, 0}, {0, 3}}, Trajectory{{0, 0}, {0, 0}}).ok());
  const DisplacementStats stats = acc.Stats();
  EXPECT_EQ(stats.count, 2);
  EXPECT_DOUBLE_EQ(stats.ade,
                   (5.0 + 0.0 + 1.0 + 3.0) / (2 * 2));  // 1/(N P) sum.
  EXPECT_DOUBLE_EQ(stats.fde, (0.0 + 3.0) / 2);
}

TEST(DisplacementAccumulatorTest, EmptyGivesNaNAndZeroCount) {
  const DisplacementStats stats = DisplacementAccumulator().Stats();
  EXPECT_EQ(stats.count, 0);
  EXPECT_TRUE(std::isnan(stats.ade));
  EXPECT_TRUE(std::isnan(stats.fde));
}

TEST(DisplacementAccumulatorTest, RejectsAHorizonChangeAndStaysUnchanged) {
  DisplacementAccumulator acc;
  ASSERT_TRUE(
      acc.Add(Trajectory{{1, 0}, {2, 0}}, Trajectory{{0, 0}, {0, 0}}).ok());
  EXPECT_EQ(acc.Add(Trajectory{{1, 0}}, Trajectory{{0, 0}}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      acc.Add(Trajectory{{1, 0}, {INFINITY, 0}}, Trajectory{{0, 0}, {0, 0}})
          .code(),
      absl::StatusCode::kInvalidArgument);
  const DisplacementStats stats = acc.Stats();
  EXPECT_EQ(stats.count, 1);
  EXPECT_DOUBLE_EQ(stats.ade, 1.5);
  EXPECT_DOUBLE_EQ(stats.fde, 2.0);
}

TEST(DisplacementAccumulatorTest, BestOfKChoosesAdeAndFdeIndependently) {
  // One agent, P = 2, truth at the origin.
  // Sample 0 errors (0, 6): ADE 3, FDE 6. Sample 1 errors (4, 4): ADE 4, FDE 4.
  // The best ADE comes from sample 0 and the best FDE from sample 1.
  const std::vector<std::vector<Trajectory>> samples = {{{{0, 0}, {6, 0}}},
                                                        {{{4, 0}, {0, 4}}}};
  const std::vector<Trajectory> truths = {{{0, 0}, {0, 0}}};
  for (BestOfK mode : {BestOfK::kPerAgent, BestOfK::kPerWindow}) {
    DisplacementAccumulator acc;
    ASSERT_TRUE(acc.AddBestOfK(samples, truths, mode).ok());
    EXPECT_DOUBLE_EQ(acc.Stats().ade, 3.0);
    EXPECT_DOUBLE_EQ(acc.Stats().fde, 4.0);
  }
}

TEST(DisplacementAccumulatorTest, PerAgentAndPerWindowBestOfKDiffer) {
  // Two agents, P = 1 (so ADE = FDE per agent), truths at the origin.
  //   sample 0: agent errors 0 and 10 (window sum 10)
  //   sample 1: agent errors 4 and 4  (window sum 8)
  // Per agent: min(0, 4) + min(10, 4) = 4 -> mean 2.
  // Per window: sample 1 wins (8 < 10)      -> mean 4.
  const std::vector<std::vector<Trajectory>> samples = {{{{0, 0}}, {{10, 0}}},
                                                        {{{4, 0}}, {{0, 4}}}};
  const std::vector<Trajectory> truths = {{{0, 0}}, {{0, 0}}};
  DisplacementAccumulator per_agent;
  DisplacementAccumulator per_window;
  ASSERT_TRUE(per_agent.AddBestOfK(samples, truths, BestOfK::kPerAgent).ok());
  ASSERT_TRUE(per_window.AddBestOfK(samples, truths, BestOfK::kPerWindow).ok());
  EXPECT_EQ(per_agent.count(), 2);
  EXPECT_EQ(per_window.count(), 2);
  EXPECT_DOUBLE_EQ(per_agent.Stats().ade, 2.0);
  EXPECT_DOUBLE_EQ(per_agent.Stats().fde, 2.0);
  EXPECT_DOUBLE_EQ(per_window.Stats().ade, 4.0);
  EXPECT_DOUBLE_EQ(per_window.Stats().fde, 4.0);
}

TEST(DisplacementAccumulatorTest, BestOfOneEqualsAdd) {
  const std::vector<Trajectory> truths = {{{0, 0}, {1, 1}}, {{5, 5}, {6, 6}}};
  const std::vector<Trajectory> prediction = {{{1, 0}, {1, 3}},
                                              {{5, 6}, {9, 2}}};
  DisplacementAccumulator by_add;
  for (int i = 0; i < 2; ++i)
    ASSERT_TRUE(by_add.Add(prediction[i], truths[i]).ok());
  DisplacementAccumulator by_best;
  ASSERT_TRUE(
      by_best.AddBestOfK({prediction}, truths, BestOfK::kPerWindow).ok());
  EXPECT_DOUBLE_EQ(by_best.Stats().ade, by_add.Stats().ade);
  EXPECT_DOUBLE_EQ(by_best.Stats().fde, by_add.Stats().fde);
  EXPECT_EQ(by_best.count(), 2);
}

TEST(DisplacementAccumulatorTest, BestOfKRejectsBadShapesWithoutAdding) {
  const std::vector<Trajectory> truths = {{{0, 0}}, {{0, 0}}};
  DisplacementAccumulator acc;
  EXPECT_EQ(acc.AddBestOfK({}, truths, BestOfK::kPerAgent).code(),
            absl::StatusCode::kInvalidArgument);
  // Second sample is missing an agent.
  const std::vector<std::vector<Trajectory>> ragged = {{{{1, 0}}, {{1, 0}}},
                                                       {{{1, 0}}}};
  EXPECT_EQ(acc.AddBestOfK(ragged, truths, BestOfK::kPerWindow).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(acc.count(), 0);
}

}  // namespace
}  // namespace dcm::predictor
