// LatencyHistogram: a log-linear histogram of non-negative integer values
// (nanoseconds here), HdrHistogram-style: values below 128 have a bucket
// each; above, every power of two is split into 64 equal buckets, so a
// bucket's width is at most 1/64 of its lower bound (quantiles are exact to
// ~1.6%). Fixed memory (3,776 buckets up to 2^64), O(1) record, mergeable.
//
// Not thread-safe: one histogram per thread, Merge() at the end.
#ifndef DCM_BENCH_HISTOGRAM_H_
#define DCM_BENCH_HISTOGRAM_H_

#include <cstdint>
#include <vector>

namespace dcm::bench {

class LatencyHistogram {
 public:
  LatencyHistogram();

  void Record(uint64_t value);
  void Merge(const LatencyHistogram& other);

  uint64_t count() const { return count_; }
  uint64_t min() const { return count_ == 0 ? 0 : min_; }
  uint64_t max() const { return max_; }
  double mean() const;

  // Returns the value at quantile q in [0, 1]: the midpoint of the bucket
  // holding the ceil(q * count)-th smallest value (clamped to [min, max]);
  // 0 when empty.
  uint64_t Quantile(double q) const;

  // Bucket arithmetic, public for tests.
  static int BucketOf(uint64_t value);
  static uint64_t BucketLow(int bucket);
  static uint64_t BucketHigh(int bucket);  // exclusive

 private:
  std::vector<uint64_t> buckets_;
  uint64_t count_ = 0;
  uint64_t min_ = UINT64_MAX;
  uint64_t max_ = 0;
  long double sum_ = 0;
};

// Exact statistics of a small sample (per-step or per-epoch times), for
// which a histogram is not needed; 0 for an empty sample.
// The median (the mean of the two middle values for an even count).
double Median(std::vector<double> sample);
// The nearest-rank quantile: the value at index min(n - 1, floor(q * n)) of
// the sorted sample, q in [0, 1].
double Quantile(std::vector<double> sample, double q);

}  // namespace dcm::bench

#endif  // DCM_BENCH_HISTOGRAM_H_
