#include "bench/server_timing.h"

#include <gtest/gtest.h>

namespace dcm::bench {
namespace {

TEST(ServerTimingTest, ParsesWhatTheServerWrites) {
  const auto t = ParseServerTiming(
      "validate=12.500,queue=3.000,inputs=40.000,model=600.250,outputs=9.000,"
      "response=7.000,total=680.000,batch_agents=10,inline=1");
  ASSERT_TRUE(t.has_value());
  EXPECT_DOUBLE_EQ(t->validate, 12.5);
  EXPECT_DOUBLE_EQ(t->model, 600.25);
  EXPECT_DOUBLE_EQ(t->total, 680.0);
  EXPECT_EQ(t->batch_agents, 10);
  EXPECT_TRUE(t->computed_inline);
}

TEST(ServerTimingTest, RefusesMissingOrBadStages) {
  EXPECT_FALSE(ParseServerTiming("").has_value());
  EXPECT_FALSE(ParseServerTiming("validate=1,queue=2").has_value());
  EXPECT_FALSE(ParseServerTiming("validate=1,queue=x,inputs=1,model=1,outputs=1,"
                                 "response=1,total=1")
                   .has_value());
  EXPECT_FALSE(ParseServerTiming("validate=1,queue=nan,inputs=1,model=1,"
                                 "outputs=1,response=1,total=1")
                   .has_value());
}

ServerTiming Server(double model, double total, bool inline_compute) {
  ServerTiming s;
  s.validate = 10;
  s.queue = 5;
  s.inputs = 20;
  s.model = model;
  s.outputs = 5;
  s.response = 10;
  s.total = total;
  s.computed_inline = inline_compute;
  return s;
}

TEST(ServerTimingTest, BreakdownQuantilesAndTheTail) {
  // 100 requests: 99 fast (model 500 us), one slow one whose time went to
  // the model (5,000 us); latencies 700 us and 6,000 us, 50 us of sender lag.
  std::vector<TimedRequest> requests;
  for (int i = 0; i < 99; ++i)
    requests.push_back({700, 650, Server(500, 550, i % 3 == 0)});
  requests.push_back({6000, 5950, Server(5000, 5050, false)});
  requests.push_back({900, 850, std::nullopt});  // no server timing: ignored
  const StageBreakdown b = Breakdown(requests);
  EXPECT_EQ(b.requests, 100);
  // Nearest rank: p99 of 100 values is the 99th smallest = a fast one.
  EXPECT_DOUBLE_EQ(b.p50[4], 500);   // model
  EXPECT_DOUBLE_EQ(b.p99[4], 500);
  EXPECT_DOUBLE_EQ(b.p50[0], 50);    // send lag
  EXPECT_DOUBLE_EQ(b.p50[7], 100);   // transport = 650 - 550
  EXPECT_DOUBLE_EQ(b.p50[8], 700);   // total = latency
  // Every request is >= the p99 latency (700): the tail holds all 100, and
  // its model mean is (99 * 500 + 5000) / 100.
  EXPECT_EQ(b.tail_requests, 100);
  EXPECT_DOUBLE_EQ(b.tail_mean[4], (99 * 500.0 + 5000) / 100);
  EXPECT_NEAR(b.inline_share, 33.0 / 100, 1e-12);
}

TEST(ServerTimingTest, TheTailIsTheSlowRequests) {
  std::vector<TimedRequest> requests;
  for (int i = 0; i < 200; ++i)
    requests.push_back({700.0 + i, 650.0 + i, Server(500, 550 + i, false)});
  requests.push_back({9000, 8950, Server(8000, 8850, false)});
  requests.push_back({9100, 9050, Server(100, 8950, false)});  // queue-bound
  const StageBreakdown b = Breakdown(requests);
  // 202 requests: p99 = rank ceil(199.98) = 200th smallest = 899 (the last
  // fast one); the tail is it and the two slow ones.
  EXPECT_EQ(b.tail_requests, 3);
  EXPECT_DOUBLE_EQ(b.tail_mean[4], (500 + 8000 + 100) / 3.0);
  EXPECT_EQ(BreakdownCell(b.p50).substr(0, 11), "0.050 / 0.0");
}

}  // namespace
}  // namespace dcm::bench
