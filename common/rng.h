// A seeded pseudo-random generator whose streams are identical on every
// platform and standard library (std::normal_distribution is not), so that
// "same seed, same bytes" holds for generated data.
#ifndef DCM_COMMON_RNG_H_
#define DCM_COMMON_RNG_H_

#include <cstdint>

namespace dcm {

// xoshiro256** seeded through splitmix64. Not thread-safe; one per thread.
class Rng {
 public:
  explicit Rng(uint64_t seed);

  // Returns the next raw 64-bit value.
  uint64_t Next();
  // Returns a double uniform in [0, 1).
  double Uniform();
  // Returns a double uniform in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Returns an integer uniform in [0, n). Requires n > 0.
  uint64_t UniformInt(uint64_t n);
  // Returns a standard normal deviate (Box-Muller, both halves used).
  double Normal();
  double Normal(double mean, double stddev) { return mean + stddev * Normal(); }
  // Returns true with probability p.
  bool Bernoulli(double p) { return Uniform() < p; }

 private:
  uint64_t s_[4];
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace dcm

#endif  // DCM_COMMON_RNG_H_
