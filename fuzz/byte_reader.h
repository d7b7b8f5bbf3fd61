// ByteReader: typed values taken from the front of a fuzz input, for the
// structure-aware targets (predict_request_fuzzer, upload_stream_fuzzer).
// libFuzzer's FuzzedDataProvider does this, but it ships only with clang's
// runtime headers (libclang-rt-14-dev), and the same targets also build with
// g++ into the normal build's replay tests (fuzz/replay_main.cc), where
// clang is not installed. An exhausted input yields zeros, so every input is
// a valid sequence of choices.
#ifndef DCM_FUZZ_BYTE_READER_H_
#define DCM_FUZZ_BYTE_READER_H_

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>

namespace dcm::fuzz {

class ByteReader {
 public:
  ByteReader(const uint8_t* data, size_t size) : data_(data), size_(size) {}

  size_t remaining() const { return size_ - at_; }

  // The next sizeof(T) bytes (fewer at the end, zero-filled).
  template <typename T>
  T Integral() {
    static_assert(std::is_integral_v<T>);
    using U = std::make_unsigned_t<T>;
    U v = 0;
    for (size_t i = 0; i < sizeof(T) && at_ < size_; ++i) {
      v = static_cast<U>(v | static_cast<U>(static_cast<U>(data_[at_++]) << (8 * i)));
    }
    return static_cast<T>(v);
  }

  // Uniform-ish in [lo, hi] (inclusive); lo when lo >= hi.
  template <typename T>
  T InRange(T lo, T hi) {
    static_assert(std::is_integral_v<T>);
    if (lo >= hi) return lo;
    const uint64_t span = static_cast<uint64_t>(hi) - static_cast<uint64_t>(lo);
    const uint64_t raw = Integral<uint64_t>();
    const uint64_t offset = span == std::numeric_limits<uint64_t>::max() ? raw : raw % (span + 1);
    return static_cast<T>(static_cast<uint64_t>(lo) + offset);
  }

  bool Bool() { return (Integral<uint8_t>() & 1) != 0; }

  // Any bit pattern: NaNs, infinities, subnormals included.
  double AnyDouble() {
    const uint64_t bits = Integral<uint64_t>();
    double d;
    std::memcpy(&d, &bits, sizeof d);
    return d;
  }

  // In [lo, hi], 2^32 steps.
  double DoubleInRange(double lo, double hi) {
    const double unit = static_cast<double>(Integral<uint32_t>()) / 4294967295.0;
    return lo + (hi - lo) * unit;
  }

  // A string of 0..max_length bytes.
  std::string String(size_t max_length) {
    const size_t want = InRange<size_t>(0, max_length);
    const size_t n = want < remaining() ? want : remaining();
    std::string s(reinterpret_cast<const char*>(data_ + at_), n);
    at_ += n;
    return s;
  }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t at_ = 0;
};

}  // namespace dcm::fuzz

#endif  // DCM_FUZZ_BYTE_READER_H_
