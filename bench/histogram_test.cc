#include "bench/histogram.h"

#include <gtest/gtest.h>

#include <random>

namespace dcm::bench {
namespace {

TEST(LatencyHistogramTest, BucketsTileTheValuesWithBoundedRelativeWidth) {
  int previous = -1;
  for (uint64_t v : {0ull, 1ull, 127ull, 128ull, 130ull, 255ull, 256ull,
                     1000ull, 123456ull, 999999999ull, (1ull << 40) + 5,
                     ~0ull}) {
    const int b = LatencyHistogram::BucketOf(v);
    EXPECT_GT(b, previous) << v;
    previous = b;
    EXPECT_LE(LatencyHistogram::BucketLow(b), v) << v;
    if (v != ~0ull) EXPECT_GT(LatencyHistogram::BucketHigh(b), v) << v;
    const double width = static_cast<double>(LatencyHistogram::BucketHigh(b) -
                                             LatencyHistogram::BucketLow(b));
    EXPECT_LE(width, std::max(1.0, LatencyHistogram::BucketLow(b) / 64.0)) << v;
  }
  // Consecutive buckets are adjacent.
  for (int b = 0; b < 1000; ++b) {
    EXPECT_EQ(LatencyHistogram::BucketHigh(b), LatencyHistogram::BucketLow(b + 1));
  }
}

TEST(LatencyHistogramTest, QuantilesOfAUniformSampleAreWithinBucketError) {
  LatencyHistogram h;
  for (uint64_t v = 1; v <= 100000; ++v) h.Record(v * 10);  // 10 ns .. 1 ms
  EXPECT_EQ(h.count(), 100000u);
  EXPECT_EQ(h.min(), 10u);
  EXPECT_EQ(h.max(), 1000000u);
  EXPECT_NEAR(h.mean(), 500005.0, 1e-6);
  for (double q : {0.5, 0.9, 0.99, 0.999}) {
    const double exact = q * 1000000.0;
    EXPECT_NEAR(static_cast<double>(h.Quantile(q)), exact, exact / 64) << q;
  }
  EXPECT_EQ(h.Quantile(1.0), 1000000u);
  EXPECT_EQ(h.Quantile(0.0), 10u);
}

TEST(LatencyHistogramTest, MergeEqualsRecordingEverythingInOne) {
  std::mt19937_64 rng(3);
  std::lognormal_distribution<double> d(13.0, 1.0);
  LatencyHistogram all, a, b;
  for (int i = 0; i < 20000; ++i) {
    const uint64_t v = static_cast<uint64_t>(d(rng));
    all.Record(v);
    (i % 3 == 0 ? a : b).Record(v);
  }
  a.Merge(b);
  EXPECT_EQ(a.count(), all.count());
  EXPECT_EQ(a.min(), all.min());
  EXPECT_EQ(a.max(), all.max());
  for (double q : {0.1, 0.5, 0.99, 0.999}) EXPECT_EQ(a.Quantile(q), all.Quantile(q));
}

TEST(LatencyHistogramTest, EmptyIsZero) {
  LatencyHistogram h;
  EXPECT_EQ(h.Quantile(0.5), 0u);
  EXPECT_EQ(h.min(), 0u);
  EXPECT_EQ(h.mean(), 0.0);
}

TEST(SampleStatisticsTest, MedianAndNearestRankQuantile) {
  EXPECT_EQ(Median({3, 1, 2}), 2.0);
  EXPECT_EQ(Median({4, 1, 3, 2}), 2.5);  // the two middle values' mean
  EXPECT_EQ(Median({}), 0.0);
  const std::vector<double> ten = {10, 9, 8, 7, 6, 5, 4, 3, 2, 1};
  EXPECT_EQ(Quantile(ten, 0.0), 1.0);
  EXPECT_EQ(Quantile(ten, 0.1), 2.0);  // index floor(0.1 * 10) = 1
  EXPECT_EQ(Quantile(ten, 0.9), 10.0);
  EXPECT_EQ(Quantile(ten, 1.0), 10.0);  // clamped to the last
  EXPECT_EQ(Quantile({}, 0.5), 0.0);
}

}  // namespace
}  // namespace dcm::bench
