#include "predictor/lstm_kernel.h"

#include <cstring>

#include "predictor/vector8.h"

namespace dcm::predictor {
namespace {

using vec::kLanes;
using vec::Load;
using vec::Splat;
using vec::Store;
using vec::V8;
using vec::V8i;

#define DCM_LSTM_CLONES DCM_KERNEL_CLONES("arch=x86-64-v3", "default")

// e^x, Cephes' expf: x = n ln2 + r with |r| <= ln2 / 2, e^r by a degree-6
// polynomial, 2^n through the exponent bits. Inputs are clamped to
// [-87, 88], where 2^n stays a normal float; below, the result is ~1e-38
// (what sigmoid and tanh below need: 0 for practical purposes).
__attribute__((always_inline)) inline V8 Exp(V8 x) {
  const V8 hi = Splat(88.0f);
  const V8 lo = Splat(-87.0f);
  x = x > hi ? hi : x;
  x = x < lo ? lo : x;
  // n = floor(x log2(e) + 1/2)
  const V8 t = x * 1.44269504088896341f + 0.5f;
  V8 n = __builtin_convertvector(__builtin_convertvector(t, V8i), V8);
  n = n > t ? n - 1.0f : n;
  x = x - n * 0.693359375f;
  x = x - n * -2.12194440e-4f;
  const V8 z = x * x;
  V8 p = Splat(1.9875691500e-4f);
  p = p * x + 1.3981999507e-3f;
  p = p * x + 8.3334519073e-3f;
  p = p * x + 4.1665795894e-2f;
  p = p * x + 1.6666665459e-1f;
  p = p * x + 5.0000001201e-1f;
  p = p * z + x + 1.0f;
  const V8i bits = (__builtin_convertvector(n, V8i) + 127) << 23;
  V8 scale;
  std::memcpy(&scale, &bits, sizeof(V8));
  return p * scale;
}

__attribute__((always_inline)) inline V8 Sigmoid(V8 x) {
  return 1.0f / (1.0f + Exp(-x));
}

// tanh x = 2 sigmoid(2x) - 1 (absolute error ~1e-7 near 0, where the
// relative one grows: what the LSTM's sums see is the absolute one).
__attribute__((always_inline)) inline V8 Tanh(V8 x) {
  return 2.0f / (1.0f + Exp(-2.0f * x)) - 1.0f;
}

// The cell update of one row from its gate pre-activations (gate order i,
// f, g, o; hv vectors per gate): c and h replaced.
__attribute__((always_inline)) inline void Update(const V8* acc, int64_t hv,
                                                  float* h, float* c) {
  for (int64_t v = 0; v < hv; ++v) {
    const V8 i = Sigmoid(acc[v]);
    const V8 f = Sigmoid(acc[hv + v]);
    const V8 g = Tanh(acc[2 * hv + v]);
    const V8 o = Sigmoid(acc[3 * hv + v]);
    const V8 cell = f * Load(c + v * kLanes) + i * g;
    Store(c + v * kLanes, cell);
    Store(h + v * kLanes, o * Tanh(cell));
  }
}

// Gate pre-activations of R rows: out[r * vecs + j] = bias_j + sum_k
// rows[r][k] w_t[k, j] (vector j of the 4 hidden gates). Two gate vectors at
// a time over the R rows keep 2 R accumulators and the two weight vectors in
// registers (11 of AVX2's 16 for R = 4), each weight load serving R rows.
// A row's sums run in the same order whatever R: its result does not depend
// on the rows beside it.
template <int R>
__attribute__((always_inline)) inline void Gates(const float* w_t,
                                                 const float* bias,
                                                 int64_t inputs, int64_t vecs,
                                                 const float* const* rows,
                                                 V8* out) {
  const int64_t gates = vecs * kLanes;
  for (int64_t j = 0; j < vecs; j += 2) {
    V8 a0[R];
    V8 a1[R];
    const V8 b0 = Load(bias + j * kLanes);
    const V8 b1 = Load(bias + (j + 1) * kLanes);
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) {
      a0[r] = b0;
      a1[r] = b1;
    }
    for (int64_t k = 0; k < inputs; ++k) {
      const float* wk = w_t + k * gates + j * kLanes;
      const V8 w0 = Load(wk);
      const V8 w1 = Load(wk + kLanes);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) {
        const float v = rows[r][k];
        a0[r] += v * w0;
        a1[r] += v * w1;
      }
    }
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) {
      out[r * vecs + j] = a0[r];
      out[r * vecs + j + 1] = a1[r];
    }
  }
}

constexpr int kRowBlock = 4;

DCM_LSTM_CLONES void StepRows(const float* w_t, const float* bias, int64_t in,
                              int64_t hidden, float* xh, int64_t stride,
                              int64_t rows, float* c) {
  V8 acc[kRowBlock * 4 * LstmKernel::kMaxHidden / kLanes];
  const int64_t vecs = 4 * hidden / kLanes;  // even: hidden % 8 == 0
  const int64_t hv = hidden / kLanes;
  const int64_t inputs = in + hidden;
  int64_t r = 0;
  for (; r + kRowBlock <= rows; r += kRowBlock) {
    const float* block[kRowBlock];
    for (int q = 0; q < kRowBlock; ++q) block[q] = xh + (r + q) * stride;
    Gates<kRowBlock>(w_t, bias, inputs, vecs, block, acc);
    for (int q = 0; q < kRowBlock; ++q) {
      Update(acc + q * vecs, hv, xh + (r + q) * stride + in,
             c + (r + q) * hidden);
    }
  }
  for (; r < rows; ++r) {
    const float* row = xh + r * stride;
    Gates<1>(w_t, bias, inputs, vecs, &row, acc);
    Update(acc, hv, xh + r * stride + in, c + r * hidden);
  }
}

}  // namespace

LstmKernel::LstmKernel(const float* w_ih, const float* w_hh, const float* b_ih,
                       const float* b_hh, int64_t in, int64_t hidden)
    : in_(in), hidden_(hidden) {
  const int64_t gates = 4 * hidden;
  weights_t_.resize(static_cast<size_t>((in + hidden) * gates));
  for (int64_t g = 0; g < gates; ++g) {
    for (int64_t k = 0; k < in; ++k)
      weights_t_[static_cast<size_t>(k * gates + g)] = w_ih[g * in + k];
    for (int64_t k = 0; k < hidden; ++k)
      weights_t_[static_cast<size_t>((in + k) * gates + g)] =
          w_hh[g * hidden + k];
  }
  bias_.assign(static_cast<size_t>(gates), 0.0f);
  for (int64_t g = 0; g < gates; ++g) {
    if (b_ih != nullptr) bias_[static_cast<size_t>(g)] += b_ih[g];
    if (b_hh != nullptr) bias_[static_cast<size_t>(g)] += b_hh[g];
  }
}

void LstmKernel::Step(float* xh, int64_t stride, int64_t rows, float* c) const {
  StepRows(weights_t_.data(), bias_.data(), in_, hidden_, xh, stride, rows, c);
}

}  // namespace dcm::predictor
