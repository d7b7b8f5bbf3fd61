#include "trainer/readers.h"

#include <gtest/gtest.h>

#include "trainer/test_util.h"

namespace dcm::trainer {
namespace {

using testing::FreshTempDir;
using testing::WriteTemp;

class ReadersTest : public ::testing::Test {
 protected:
  std::string dir_ = FreshTempDir("readers_test");
};

TEST_F(ReadersTest, EwapReadsFrameAgentAndXYColumns) {
  const std::string path =
      WriteTemp(dir_, "obsmat.txt",
                "   7.8000000e+02   1.0000000e+00   8.4568443e+00   "
                "0.0000000e+00   3.5880664e+00   1.6717144e+00   "
                "0.0000000e+00   1.7629183e-01\n"
                "786 2 1.5 0 -2.25 0 0 0\n");
  auto records = ReadEwapObsmat(path);
  ASSERT_TRUE(records.ok()) << records.status();
  ASSERT_EQ(records->size(), 2u);
  EXPECT_EQ((*records)[0].frame, 780);
  EXPECT_EQ((*records)[0].agent, 1);
  EXPECT_DOUBLE_EQ((*records)[0].position.x, 8.4568443);
  EXPECT_DOUBLE_EQ((*records)[0].position.y,
                   3.5880664);  // Column 5 (y), not 4 (z).
  EXPECT_EQ((*records)[1].agent, 2);
  EXPECT_DOUBLE_EQ((*records)[1].position.y, -2.25);
}

TEST_F(ReadersTest, EwapRefusesWrongColumnCountWithFileAndLine) {
  const std::string path =
      WriteTemp(dir_, "bad.txt", "780 1 1 0 2 0 0 0\n786 1 1 0 2 0 0\n");
  auto records = ReadEwapObsmat(path);
  ASSERT_FALSE(records.ok());
  EXPECT_EQ(records.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(records.status().message().find("bad.txt:2: expected 8 columns"),
            std::string::npos)
      << records.status();
}

TEST_F(ReadersTest, EwapRefusesNonNumbersFractionalFramesAndDuplicates) {
  auto text = ReadEwapObsmat(WriteTemp(dir_, "a.txt", "780 1 1 0 2 0 0 x\n"));
  EXPECT_NE(text.status().message().find("a.txt:1: not a finite number: 'x'"),
            std::string::npos);
  auto frac = ReadEwapObsmat(WriteTemp(dir_, "b.txt", "780.5 1 1 0 2 0 0 0\n"));
  EXPECT_NE(frac.status().message().find("b.txt:1: frame must be an integer"),
            std::string::npos);
  auto dup = ReadEwapObsmat(
      WriteTemp(dir_, "c.txt", "780 1 1 0 2 0 0 0\n780 1 3 0 4 0 0 0\n"));
  EXPECT_NE(dup.status().message().find(
                "c.txt:2: pedestrian 1 appears twice in frame 780"),
            std::string::npos);
  auto nan = ReadEwapObsmat(WriteTemp(dir_, "d.txt", "780 1 nan 0 2 0 0 0\n"));
  EXPECT_FALSE(nan.ok());
}

TEST_F(ReadersTest, EwapMissingFileIsNotFoundAndEmptyFileRefused) {
  EXPECT_EQ(ReadEwapObsmat(dir_ + "/nope.txt").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_FALSE(ReadEwapObsmat(WriteTemp(dir_, "empty.txt", "\n\n")).ok());
}

TEST_F(ReadersTest, SganReadsTabSeparatedFloatsIds) {
  const std::string path =
      WriteTemp(dir_, "s.txt", "780\t1.0\t8.46\t3.59\n790\t1.0\t9.57\t3.79\n");
  auto records = ReadSganText(path);
  ASSERT_TRUE(records.ok()) << records.status();
  ASSERT_EQ(records->size(), 2u);
  EXPECT_EQ((*records)[1].frame, 790);
  EXPECT_EQ((*records)[1].agent, 1);
  EXPECT_DOUBLE_EQ((*records)[1].position.x, 9.57);
  EXPECT_DOUBLE_EQ((*records)[1].position.y, 3.79);
  auto bad = ReadSganText(WriteTemp(dir_, "s2.txt", "780\t1.0\t8.46\n"));
  EXPECT_NE(bad.status().message().find("s2.txt:1: expected 4 columns"),
            std::string::npos);
}

constexpr char kVsp[] =
    "2 - the number of splines\n"
    "3 - Num of control points\n"
    "0.000000 0.000000 5 90.0 - (2D point, m_id)\n"
    "10.000000 20.000000 15 90.0 - (2D point, m_id)\n"
    "30.000000 20.000000 35 90.0 - (2D point, m_id)\n"
    "1 - Num of control points\n"
    "-360.000000 288.000000 40 0.0 - (2D point, m_id)\n";

TEST_F(ReadersTest, VspInterpolatesAtMultiplesOfTheStepInsideTheSpline) {
  auto vsp = ReadVsp(WriteTemp(dir_, "a.vsp", kVsp));
  ASSERT_TRUE(vsp.ok()) << vsp.status();
  ASSERT_EQ(vsp->splines.size(), 2u);
  EXPECT_TRUE(vsp->line_obstacles.empty());
  const std::vector<Record> r = SampleVsp(*vsp, 10, 360, 288);
  // Spline 1 spans frames 5..35: samples at 10, 20, 30. Spline 2: frame 40.
  ASSERT_EQ(r.size(), 4u);
  // Frame 10: halfway between (0,0)@5 and (10,20)@15 -> (5, 10) -> col 365, row
  // 278.
  EXPECT_EQ(r[0].frame, 10);
  EXPECT_EQ(r[0].agent, 1);
  EXPECT_DOUBLE_EQ(r[0].position.x, 365.0);
  EXPECT_DOUBLE_EQ(r[0].position.y, 278.0);
  // Frame 20: a quarter from (10,20)@15 to (30,20)@35 -> (15, 20).
  EXPECT_EQ(r[1].frame, 20);
  EXPECT_DOUBLE_EQ(r[1].position.x, 375.0);
  EXPECT_DOUBLE_EQ(r[1].position.y, 268.0);
  EXPECT_EQ(r[2].frame, 30);
  EXPECT_DOUBLE_EQ(r[2].position.x, 385.0);
  // The top-left corner of a 720x576 image: y up, origin at the centre.
  EXPECT_EQ(r[3].agent, 2);
  EXPECT_EQ(r[3].frame, 40);
  EXPECT_DOUBLE_EQ(r[3].position.x, 0.0);
  EXPECT_DOUBLE_EQ(r[3].position.y, 0.0);
}

TEST_F(ReadersTest, VspParsesTheObstacleTrailer) {
  const std::string text =
      std::string(kVsp) +
      "1 - number of line obstacles\n"
      "-379.0 -300.0 380.0 -300.0 1 - left(x,y) right(x,y), type\n"
      "2 - number of cylinder obstacles\n"
      "12.0 -56.0 (center)\n10.0 2 27 (radius, type, id)\n"
      "3494 4294 (start and end time)\n"
      "1.5 2.5 (center)\n4.0 1 28 (radius, type, id)\n"
      "10 20 (start and end time)\n";
  auto vsp = ReadVsp(WriteTemp(dir_, "b.vsp", text));
  ASSERT_TRUE(vsp.ok()) << vsp.status();
  ASSERT_EQ(vsp->line_obstacles.size(), 1u);
  EXPECT_DOUBLE_EQ(vsp->line_obstacles[0].b.x, 380.0);
  EXPECT_EQ(vsp->line_obstacles[0].type, 1);
  ASSERT_EQ(vsp->cylinder_obstacles.size(), 2u);
  EXPECT_DOUBLE_EQ(vsp->cylinder_obstacles[0].center.y, -56.0);
  EXPECT_DOUBLE_EQ(vsp->cylinder_obstacles[0].radius, 10.0);
  EXPECT_EQ(vsp->cylinder_obstacles[0].id, 27);
  EXPECT_EQ(vsp->cylinder_obstacles[0].end_frame, 4294);
  EXPECT_EQ(vsp->cylinder_obstacles[1].type, 1);
}

TEST_F(ReadersTest, VspRefusesMalformedFilesWithLineNumbers) {
  auto truncated =
      ReadVsp(WriteTemp(dir_, "t.vsp",
                        "1 - the number of splines\n3 - Num of control points\n"
                        "0 0 5 90 - c\n1 1 6 90 - c\n"));
  ASSERT_FALSE(truncated.ok());
  EXPECT_NE(
      truncated.status().message().find("t.vsp:4: unexpected end of file"),
      std::string::npos)
      << truncated.status();
  auto backwards =
      ReadVsp(WriteTemp(dir_, "b.vsp",
                        "1 - the number of splines\n2 - Num of control points\n"
                        "0 0 5 90 - c\n1 1 5 90 - c\n"));
  EXPECT_NE(backwards.status().message().find(
                "b.vsp:4: spline 1: control point frame 5"),
            std::string::npos)
      << backwards.status();
  auto garbage =
      ReadVsp(WriteTemp(dir_, "g.vsp", std::string(kVsp) + "hello\n"));
  EXPECT_NE(garbage.status().message().find("g.vsp:8:"), std::string::npos)
      << garbage.status();
  auto short_point =
      ReadVsp(WriteTemp(dir_, "s.vsp",
                        "1 - the number of splines\n1 - Num of control points\n"
                        "0 0 - c\n"));
  EXPECT_NE(short_point.status().message().find("s.vsp:3: expected 4 numbers"),
            std::string::npos)
      << short_point.status();
}

// The fuzzer's finding (fuzz/corpus/ucy_vsp_fuzzer/huge_control_point_count):
// a 26-byte file declaring 6,666,666,666 control points used to reserve
// 213 GB up front; it is an ordinary truncated file.
TEST_F(ReadersTest, VspDeclaringBillionsOfPointsIsATruncatedFile) {
  auto huge = ReadVsp(WriteTemp(dir_, "h.vsp", "666666666 - Nmi\n6666666666"));
  ASSERT_FALSE(huge.ok());
  EXPECT_NE(huge.status().message().find("h.vsp:2: unexpected end of file"),
            std::string::npos)
      << huge.status();
}

}  // namespace
}  // namespace dcm::trainer
