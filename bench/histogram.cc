#include "bench/histogram.h"

#include <algorithm>
#include <cmath>

namespace dcm::bench {
namespace {

constexpr int kLinear = 128;     // values 0..127: one bucket each
constexpr int kSubBits = 6;      // 64 sub-buckets per power of two above
constexpr int kSub = 1 << kSubBits;
// Highest bit index 63 -> shift 57 -> last bucket 128 + 56 * 64 + 63.
constexpr int kBuckets = kLinear + (63 - kSubBits) * kSub;

}  // namespace

LatencyHistogram::LatencyHistogram() : buckets_(kBuckets, 0) {}

int LatencyHistogram::BucketOf(uint64_t value) {
  if (value < static_cast<uint64_t>(kLinear)) return static_cast<int>(value);
  const int msb = 63 - __builtin_clzll(value);  // >= 7
  const int shift = msb - kSubBits;             // >= 1
  const int sub = static_cast<int>(value >> shift) - kSub;  // 0..63
  return kLinear + (shift - 1) * kSub + sub;
}

uint64_t LatencyHistogram::BucketLow(int bucket) {
  if (bucket < kLinear) return static_cast<uint64_t>(bucket);
  const int shift = (bucket - kLinear) / kSub + 1;
  const uint64_t sub = static_cast<uint64_t>((bucket - kLinear) % kSub + kSub);
  return sub << shift;
}

uint64_t LatencyHistogram::BucketHigh(int bucket) {
  if (bucket < kLinear) return static_cast<uint64_t>(bucket) + 1;
  const int shift = (bucket - kLinear) / kSub + 1;
  return BucketLow(bucket) + (uint64_t{1} << shift);
}

void LatencyHistogram::Record(uint64_t value) {
  ++buckets_[BucketOf(value)];
  ++count_;
  min_ = std::min(min_, value);
  max_ = std::max(max_, value);
  sum_ += value;
}

void LatencyHistogram::Merge(const LatencyHistogram& other) {
  for (int i = 0; i < kBuckets; ++i) buckets_[i] += other.buckets_[i];
  count_ += other.count_;
  min_ = std::min(min_, other.min_);
  max_ = std::max(max_, other.max_);
  sum_ += other.sum_;
}

double LatencyHistogram::mean() const {
  return count_ == 0 ? 0.0 : static_cast<double>(sum_ / count_);
}

uint64_t LatencyHistogram::Quantile(double q) const {
  if (count_ == 0) return 0;
  q = std::clamp(q, 0.0, 1.0);
  const uint64_t rank = std::max<uint64_t>(
      1, static_cast<uint64_t>(std::ceil(q * static_cast<double>(count_))));
  uint64_t seen = 0;
  for (int i = 0; i < kBuckets; ++i) {
    seen += buckets_[i];
    if (seen >= rank) {
      const uint64_t mid = BucketLow(i) + (BucketHigh(i) - 1 - BucketLow(i)) / 2;
      return std::clamp(mid, min(), max_);
    }
  }
  return max_;
}

double Median(std::vector<double> sample) {
  if (sample.empty()) return 0;
  std::sort(sample.begin(), sample.end());
  const size_t n = sample.size();
  return n % 2 == 1 ? sample[n / 2] : 0.5 * (sample[n / 2 - 1] + sample[n / 2]);
}

double Quantile(std::vector<double> sample, double q) {
  if (sample.empty()) return 0;
  std::sort(sample.begin(), sample.end());
  const size_t n = sample.size();
  return sample[std::min(n - 1,
                         static_cast<size_t>(q * static_cast<double>(n)))];
}

}  // namespace dcm::bench
