#include "predictor/constant_velocity.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"

namespace dcm::predictor {
namespace {

TEST(ConstantVelocityTest, RepeatsTheLastDisplacement) {
  // Last displacement (3,5) - (1,2) = (2,3); the first one, (1,2), is ignored.
  const std::vector<Point2> observed = {{0, 0}, {1, 2}, {3, 5}};
  const absl::StatusOr<std::vector<Point2>> future =
      PredictConstantVelocity(observed, 3);
  ASSERT_TRUE(future.ok()) << future.status();
  const std::vector<Point2> expected = {{5, 8}, {7, 11}, {9, 14}};
  EXPECT_EQ(*future, expected);
}

TEST(ConstantVelocityTest, ZeroHorizonIsEmptyAndBadInputsFail) {
  const std::vector<Point2> observed = {{0, 0}, {1, 2}};
  ASSERT_TRUE(PredictConstantVelocity(observed, 0).ok());
  EXPECT_TRUE(PredictConstantVelocity(observed, 0)->empty());
  EXPECT_EQ(PredictConstantVelocity(observed, -1).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      PredictConstantVelocity(std::vector<Point2>{{1, 1}}, 4).status().code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PredictConstantVelocity(std::vector<Point2>{{0, 0}, {NAN, 1}}, 4)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dcm::predictor
