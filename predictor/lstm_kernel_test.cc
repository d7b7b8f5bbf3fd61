#include "predictor/lstm_kernel.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

namespace dcm::predictor {
namespace {

std::vector<float> Random(std::mt19937& rng, size_t n, float scale) {
  std::uniform_real_distribution<float> u(-scale, scale);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

double Sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

// The LSTM equations in double precision, the gates in LibTorch's order.
void ReferenceStep(const std::vector<float>& w_ih,
                   const std::vector<float>& w_hh,
                   const std::vector<float>& b_ih,
                   const std::vector<float>& b_hh, int64_t in, int64_t hidden,
                   const float* x, float* h, float* c) {
  std::vector<double> gates(static_cast<size_t>(4 * hidden));
  for (int64_t g = 0; g < 4 * hidden; ++g) {
    double s = double{b_ih[g]} + double{b_hh[g]};
    for (int64_t k = 0; k < in; ++k) s += double{w_ih[g * in + k]} * x[k];
    for (int64_t k = 0; k < hidden; ++k)
      s += double{w_hh[g * hidden + k]} * h[k];
    gates[g] = s;
  }
  for (int64_t u = 0; u < hidden; ++u) {
    const double i = Sigmoid(gates[u]);
    const double f = Sigmoid(gates[hidden + u]);
    const double g = std::tanh(gates[2 * hidden + u]);
    const double o = Sigmoid(gates[3 * hidden + u]);
    const double cell = f * c[u] + i * g;
    c[u] = static_cast<float>(cell);
    h[u] = static_cast<float>(o * std::tanh(cell));
  }
}

struct Case {
  int64_t in, hidden, rows;
  float weight_scale;
};

class LstmKernelTest : public ::testing::TestWithParam<Case> {};

TEST_P(LstmKernelTest, StepsEqualTheLstmEquations) {
  const Case p = GetParam();
  std::mt19937 rng(7);
  const size_t gates = static_cast<size_t>(4 * p.hidden);
  const auto w_ih = Random(rng, gates * p.in, p.weight_scale);
  const auto w_hh = Random(rng, gates * p.hidden, p.weight_scale);
  const auto b_ih = Random(rng, gates, p.weight_scale);
  const auto b_hh = Random(rng, gates, p.weight_scale);
  const LstmKernel kernel(w_ih.data(), w_hh.data(), b_ih.data(), b_hh.data(),
                          p.in, p.hidden);
  // Rows wider than [x | h] (a view into a wider buffer).
  const int64_t stride = p.in + p.hidden + 3;
  const auto x = Random(rng, static_cast<size_t>(p.rows * p.in), 2.0f);
  std::vector<float> xh(static_cast<size_t>(p.rows * stride), 0.0f);
  std::vector<float> c(static_cast<size_t>(p.rows * p.hidden), 0.0f);
  std::vector<float> h_ref(c.size(), 0.0f), c_ref = c;
  double worst = 0.0;
  // |a - b| relative to the value where the cell state has grown past 1.
  const auto err = [](double a, double b) {
    return std::abs(a - b) / std::max(1.0, std::abs(b));
  };
  for (int step = 0; step < 12; ++step) {
    for (int64_t r = 0; r < p.rows; ++r) {
      for (int64_t k = 0; k < p.in; ++k) {
        xh[r * stride + k] = x[r * p.in + k] * (step % 2 ? 1.0f : -0.5f);
      }
    }
    kernel.Step(xh.data(), stride, p.rows, c.data());
    for (int64_t r = 0; r < p.rows; ++r) {
      ReferenceStep(w_ih, w_hh, b_ih, b_hh, p.in, p.hidden,
                    xh.data() + r * stride, h_ref.data() + r * p.hidden,
                    c_ref.data() + r * p.hidden);
    }
    for (int64_t r = 0; r < p.rows; ++r) {
      for (int64_t u = 0; u < p.hidden; ++u) {
        const size_t i = static_cast<size_t>(r * p.hidden + u);
        const float h = xh[r * stride + p.in + u];
        worst = std::max({worst, err(h, h_ref[i]), err(c[i], c_ref[i])});
        // The kernel's state feeds the reference's next step: errors are not
        // allowed to compound into the comparison.
        h_ref[i] = h;
        c_ref[i] = c[i];
      }
      // Columns past [x | h] are never written.
      for (int64_t k = p.in + p.hidden; k < stride; ++k)
        ASSERT_EQ(xh[r * stride + k], 0.0f);
    }
  }
  EXPECT_LT(worst, 1e-5) << "in " << p.in << " hidden " << p.hidden;
  // The state moved: a kernel that did nothing would pass the bounds above
  // only if the reference did nothing too.
  double norm = 0.0;
  for (float v : c) norm += std::abs(v);
  EXPECT_GT(norm, 0.01 * static_cast<double>(c.size()));
}

INSTANTIATE_TEST_SUITE_P(
    Sizes, LstmKernelTest,
    ::testing::Values(Case{16, 32, 10, 0.3f},    // the paper's decoder
                      Case{32, 32, 1, 0.3f},     // its encoder, one agent
                      Case{2, 8, 3, 1.0f},       // smallest supported
                      Case{5, 64, 7, 3.0f},      // saturating gates
                      Case{48, 256, 2, 0.1f}));  // largest supported

// Batching never changes an answer: a row stepped with six others (a block of
// four and a tail) is bitwise the row stepped alone.
TEST(LstmKernelTest, ARowsResultDoesNotDependOnTheRowsBesideIt) {
  const int64_t in = 16, hidden = 32, rows = 7, width = in + hidden;
  std::mt19937 rng(3);
  const auto w_ih = Random(rng, 4 * hidden * in, 0.5f);
  const auto w_hh = Random(rng, 4 * hidden * hidden, 0.5f);
  const auto b = Random(rng, 4 * hidden, 0.5f);
  const LstmKernel kernel(w_ih.data(), w_hh.data(), b.data(), b.data(), in,
                          hidden);
  std::vector<float> xh = Random(rng, rows * width, 1.0f);
  std::vector<float> c = Random(rng, rows * hidden, 1.0f);
  std::vector<float> xh_one = xh, c_one = c;
  for (int step = 0; step < 3; ++step) {
    kernel.Step(xh.data(), width, rows, c.data());
    for (int64_t r = 0; r < rows; ++r)
      kernel.Step(xh_one.data() + r * width, width, 1,
                  c_one.data() + r * hidden);
  }
  for (size_t i = 0; i < xh.size(); ++i) ASSERT_EQ(xh[i], xh_one[i]) << i;
  for (size_t i = 0; i < c.size(); ++i) ASSERT_EQ(c[i], c_one[i]) << i;
}

TEST(LstmKernelTest, SaturatedGatesStayFinite) {
  const int64_t in = 2, hidden = 8;
  std::vector<float> w_ih(4 * hidden * in, 100.0f),
      w_hh(4 * hidden * hidden, 0.0f);
  std::vector<float> b(4 * hidden, 0.0f);
  const LstmKernel kernel(w_ih.data(), w_hh.data(), b.data(), nullptr, in,
                          hidden);
  for (float sign : {1.0f, -1.0f}) {
    std::vector<float> xh(in + hidden, 0.0f), c(hidden, 0.0f);
    xh[0] = xh[1] = sign * 50.0f;  // gates +-10^4
    kernel.Step(xh.data(), in + hidden, 1, c.data());
    for (int64_t u = 0; u < hidden; ++u) {
      const float h = xh[in + u];
      ASSERT_TRUE(std::isfinite(h) && std::isfinite(c[u]));
      // sigmoid(+-inf) = 1 / 0, tanh(+-inf) = +-1.
      EXPECT_NEAR(c[u], sign > 0 ? 1.0f : 0.0f, 1e-6);
      EXPECT_NEAR(h, sign > 0 ? std::tanh(1.0f) : 0.0f, 1e-6);
    }
  }
}

TEST(LstmKernelTest, SupportsMultiplesOfEightUpToTheMaximum) {
  EXPECT_TRUE(LstmKernel::Supports(8));
  EXPECT_TRUE(LstmKernel::Supports(32));
  EXPECT_TRUE(LstmKernel::Supports(LstmKernel::kMaxHidden));
  EXPECT_FALSE(LstmKernel::Supports(0));
  EXPECT_FALSE(LstmKernel::Supports(12));
  EXPECT_FALSE(LstmKernel::Supports(LstmKernel::kMaxHidden + 8));
}

}  // namespace
}  // namespace dcm::predictor
