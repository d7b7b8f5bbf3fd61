// The parts of data-parallel training that need no group: flags and
// environment, scene ownership, the spawned ranks' command line. The
// training itself is tested end to end in tests/distributed_train_test.cc.
#include "trainer/distributed.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <set>

namespace dcm::trainer {
namespace {

// Sets the DCM_* variables for one test and clears them afterwards.
class DistributedEnvTest : public ::testing::Test {
 protected:
  void TearDown() override {
    for (const char* name : {"DCM_RANK", "DCM_WORLD_SIZE", "DCM_DIST_ADDRESS",
                             "DCM_DIST_HOSTNAME"}) {
      ::unsetenv(name);
    }
  }
};

TEST_F(DistributedEnvTest, DefaultsToOneProcess) {
  auto options = ResolveDistributedOptions({});
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->rank, 0);
  EXPECT_EQ(options->world_size, 1);
  EXPECT_EQ(options->address, "127.0.0.1:29500");
}

TEST_F(DistributedEnvTest, FlagsWinOverTheEnvironment) {
  ::setenv("DCM_RANK", "1", 1);
  ::setenv("DCM_WORLD_SIZE", "3", 1);
  ::setenv("DCM_DIST_ADDRESS", "host0:1234", 1);
  auto from_env = ResolveDistributedOptions({});
  ASSERT_TRUE(from_env.ok()) << from_env.status();
  EXPECT_EQ(from_env->rank, 1);
  EXPECT_EQ(from_env->world_size, 3);
  EXPECT_EQ(from_env->address, "host0:1234");
  auto flags = ResolveDistributedOptions(
      {.rank = 2, .world_size = 4, .address = "10.0.0.1:29501"});
  ASSERT_TRUE(flags.ok()) << flags.status();
  EXPECT_EQ(flags->rank, 2);
  EXPECT_EQ(flags->world_size, 4);
  EXPECT_EQ(flags->address, "10.0.0.1:29501");
}

TEST_F(DistributedEnvTest, RejectsBadValues) {
  EXPECT_FALSE(ResolveDistributedOptions({.rank = 2, .world_size = 2}).ok());
  EXPECT_FALSE(ResolveDistributedOptions({.world_size = 0}).ok());
  EXPECT_FALSE(
      ResolveDistributedOptions({.world_size = 2, .address = "nohost"}).ok());
  ::setenv("DCM_RANK", "one", 1);
  const auto status = ResolveDistributedOptions({.world_size = 2}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("DCM_RANK"), std::string::npos);
}

TEST(DistributedTest, ParsesHostAndPort) {
  auto hp = ParseHostPort("host0.example:29500");
  ASSERT_TRUE(hp.ok());
  EXPECT_EQ(hp->first, "host0.example");
  EXPECT_EQ(hp->second, 29500);
  EXPECT_FALSE(ParseHostPort(":29500").ok());
  EXPECT_FALSE(ParseHostPort("host:0").ok());
  EXPECT_FALSE(ParseHostPort("host:70000").ok());
  EXPECT_FALSE(ParseHostPort("host:x").ok());
}

TEST(DistributedTest, EveryRankOwnsScenesAndEverySceneHasOneOwner) {
  for (int world = 1; world <= 5; ++world) {
    std::set<int> ranks;
    for (int64_t s = 0; s < 5; ++s) {
      const int owner = SceneOwner(s, world);
      ASSERT_GE(owner, 0);
      ASSERT_LT(owner, world);
      EXPECT_EQ(owner, s % world);  // Round-robin by index (documented).
      ranks.insert(owner);
    }
    EXPECT_EQ(static_cast<int>(ranks.size()), world);
    EXPECT_TRUE(CheckWorldSize(world, 5).ok());
  }
  EXPECT_FALSE(CheckWorldSize(6, 5).ok());
  EXPECT_FALSE(CheckWorldSize(0, 5).ok());
}

TEST(DistributedTest, SpawnedRanksRunTheCommandWithoutSpawnAndRank) {
  EXPECT_EQ(ArgsForSpawnedRank({"train", "--spawn", "--world-size", "2",
                                "--rank", "1", "--out", "x", "--rank=0"}),
            (std::vector<std::string>{"train", "--world-size", "2", "--out",
                                      "x"}));
}

TEST(DistributedTest, SpawnReportsTheFailedRank) {
  // /proc/self/exe is this test binary: ranks running a passing test
  // succeed, a rank running a failing test fails.
  const absl::Status status = SpawnLocalRanks(
      2, {"--gtest_filter=DistributedTest.SpawnedRanksRunTheCommandWithoutSpawnAndRank"},
      "");
  EXPECT_TRUE(status.ok()) << status;
  const absl::Status failed =
      SpawnLocalRanks(1, {"--gtest_filter=DistributedTest.AlwaysFailsIfRun"},
                      "");
  EXPECT_EQ(failed.code(), absl::StatusCode::kInternal);
  EXPECT_NE(failed.message().find("rank 0 of 1 failed"), std::string::npos);
}

// Only run as the child of SpawnReportsTheFailedRank.
TEST(DistributedTest, AlwaysFailsIfRun) {
  if (std::getenv("DCM_RANK") == nullptr) GTEST_SKIP() << "child only";
  FAIL() << "a spawned rank failing on purpose";
}

}  // namespace
}  // namespace dcm::trainer
