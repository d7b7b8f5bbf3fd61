#include "predictor/sample_selection.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dcm::predictor {
namespace {

using ::testing::ElementsAre;

// A 4 x 3 image whose right column (x = 3) is off ground.
GroundImage RightColumnOff() {
  GroundImage image;
  image.width = 4;
  image.height = 3;
  image.off = {0, 0, 0, 1,  //
                  0, 0, 0, 1,  //
                  0, 0, 0, 1};
  return image;
}

TEST(CountOffGroundTest, CountsMarkedPixelsAndPointsOutsideTheImage) {
  const GroundImage image = RightColumnOff();
  // (2.6, 1) rounds to column 3 (off); (3.4, 0) too; (-0.6, 0) is outside
  // (column -1); (1, 2.49) is row 2 (on ground); (1, 2.5) is row 3
  // (outside).
  const Trajectory t = {{2.6, 1}, {3.4, 0}, {-0.6, 0}, {1, 2.49}, {1, 2.5}};
  const absl::StatusOr<int> off = CountOffGround(image, t);
  ASSERT_TRUE(off.ok()) << off.status();
  EXPECT_EQ(*off, 4);
  EXPECT_EQ(*CountOffGround(image, {{0, 0}, {2.4, 2}}), 0);
}

TEST(CountOffGroundTest, RejectsAMisSizedImageAndNonFinitePoints) {
  GroundImage image = RightColumnOff();
  image.off.pop_back();
  EXPECT_EQ(CountOffGround(image, {{0, 0}}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      CountOffGround(RightColumnOff(), {{0, 0}, {NAN, 0}}).status().code(),
      absl::StatusCode::kInvalidArgument);
}

// Candidates with 0, 2, 1, 0, 3 and 1 points off ground.
std::vector<Trajectory> Candidates() {
  return {{{0, 0}, {1, 1}},          // 0
          {{3, 0}, {3, 1}},          // 2
          {{0, 0}, {3, 2}},          // 1
          {{1, 0}, {2, 2}},          // 0
          {{3, 0}, {9, 9}, {3, 2}},  // 3
          {{-5, 0}, {1, 1}}};        // 1
}

TEST(SelectOnGroundTest, KeepsTheFewestOffGroundTiesInDrawOrder) {
  const absl::StatusOr<std::vector<int>> kept =
      SelectOnGround(RightColumnOff(), Candidates(), 4, /*keep_first=*/false);
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_THAT(*kept, ElementsAre(0, 3, 2, 5));
}

TEST(SelectOnGroundTest, KeepFirstKeepsCandidateZeroWhateverItsCount) {
  std::vector<Trajectory> candidates = Candidates();
  std::swap(candidates[0], candidates[4]);  // Candidate 0 now has 3 off.
  const absl::StatusOr<std::vector<int>> kept =
      SelectOnGround(RightColumnOff(), candidates, 3, /*keep_first=*/true);
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_THAT(*kept, ElementsAre(0, 3, 4));
  // Without keep_first the same candidate is ranked last.
  EXPECT_THAT(*SelectOnGround(RightColumnOff(), candidates, 6, false),
              ElementsAre(3, 4, 2, 5, 1, 0));
}

TEST(SelectOnGroundTest, AllCandidatesOnGroundKeepsTheFirstK) {
  GroundImage open = RightColumnOff();
  std::fill(open.off.begin(), open.off.end(), 0);
  EXPECT_THAT(*SelectOnGround(open, {{{0, 0}}, {{1, 1}}, {{2, 2}}}, 2, false),
              ElementsAre(0, 1));
}

TEST(SelectOnGroundTest, RejectsABadK) {
  EXPECT_EQ(
      SelectOnGround(RightColumnOff(), Candidates(), 0, false).status().code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      SelectOnGround(RightColumnOff(), Candidates(), 7, false).status().code(),
      absl::StatusCode::kInvalidArgument);
}

// Two agents, sample-major: agent 0's candidates are Candidates(), agent 1's
// the same in reverse order.
TEST(SelectEachAgentOnGroundTest, SelectsEveryAgentApart) {
  const std::vector<Trajectory> a = Candidates();
  const std::vector<Trajectory> b(a.rbegin(), a.rend());
  std::vector<std::vector<Trajectory>> samples;
  for (size_t m = 0; m < a.size(); ++m) samples.push_back({a[m], b[m]});
  const auto kept = SelectEachAgentOnGround(RightColumnOff(), samples, 2,
                                            /*keep_first=*/false);
  ASSERT_TRUE(kept.ok()) << kept.status();
  ASSERT_EQ(kept->size(), 2u);
  // Agent 0 keeps candidates 0 and 3; agent 1 (reversed) its 2 and 5,
  // which are a[3] and a[0].
  EXPECT_EQ((*kept)[0][0], a[0]);
  EXPECT_EQ((*kept)[1][0], a[3]);
  EXPECT_EQ((*kept)[0][1], a[3]);
  EXPECT_EQ((*kept)[1][1], a[0]);
  samples[1].pop_back();
  EXPECT_EQ(SelectEachAgentOnGround(RightColumnOff(), samples, 2, false)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dcm::predictor
