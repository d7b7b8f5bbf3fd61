// LstmKernel: one LSTM layer's step for many rows at once, on plain floats,
// for inference (no autograd). The generator's encoder and decoder run it
// under c10::InferenceMode (predictor/sgan.cc says why not in training).
//
// Why hand-written: at serving sizes (10 agents, 32 hidden units) LibTorch
// 1.13's CPU LSTM is about a dozen operators per time step (two addmm, add,
// chunk, three sigmoids, two tanh, three mul, ...), each of which costs more
// in dispatch and allocation than its arithmetic; over the generator's 18
// steps that was about half of a 10-agent prediction. Here a step is one
// call: the gate pre-activations as eight-float vectors, four rows at a
// time, then the cell update, with sigmoid and tanh from a vectorised exp
// (Cephes' expf polynomial, ~2 ulp). It also beats OpenBLAS's sgemm plus
// the same update on 500 rows (dcm-bench predict 50x10: 10.3 vs 10.4 ms). No
// Debian-packaged library offers a fused LSTM cell for float rows without its
// own tensor type.
//
// Same function as torch::nn::LSTM / LSTMCell (gate order i, f, g, o):
//   gates = W_ih x + b_ih + W_hh h + b_hh
//   c' = sigmoid(f) * c + sigmoid(i) * tanh(g),  h' = sigmoid(o) * tanh(c')
// Results differ from LibTorch's by float rounding only (summation order,
// the exp approximation): |d| < 1e-5 for activations of order 1
// (lstm_kernel_test).
//
// Thread-compatible: Step is const and may run concurrently on disjoint rows.
#ifndef DCM_PREDICTOR_LSTM_KERNEL_H_
#define DCM_PREDICTOR_LSTM_KERNEL_H_

#include <cstdint>
#include <vector>

namespace dcm::predictor {

class LstmKernel {
 public:
  // Largest hidden size the kernel takes (its gate vectors live on the
  // stack).
  static constexpr int64_t kMaxHidden = 256;

  // True when the kernel can run a layer of this hidden size: a multiple of
  // 8 in [8, kMaxHidden] (each eight-float vector stays within one gate).
  static bool Supports(int64_t hidden) {
    return hidden >= 8 && hidden <= kMaxHidden && hidden % 8 == 0;
  }

  // Row-major LibTorch layouts: w_ih [4 hidden, in], w_hh [4 hidden,
  // hidden], b_ih and b_hh [4 hidden] (either may be null: no bias).
  // Requires Supports(hidden) and in >= 1. Copies the weights.
  LstmKernel(const float* w_ih, const float* w_hh, const float* b_ih,
             const float* b_hh, int64_t in, int64_t hidden);

  int64_t in() const { return in_; }
  int64_t hidden() const { return hidden_; }

  // The state of `rows` rows is kept as xh [rows, stride] (stride >=
  // in + hidden): columns [0, in) the step's input, [in, in + hidden) h; c
  // is [rows, hidden] contiguous.

  // One time step: reads x and h of every row, replaces h and c. Rows are
  // taken four at a time (each weight load serves four rows); a row's
  // result is bitwise the same whatever rows share the call.
  void Step(float* xh, int64_t stride, int64_t rows, float* c) const;

  // [in + hidden, 4 hidden] row-major: W_ih^T stacked on W_hh^T.
  const std::vector<float>& weights_t() const { return weights_t_; }
  // [4 hidden] = b_ih + b_hh.
  const std::vector<float>& bias() const { return bias_; }

 private:
  int64_t in_ = 0;
  int64_t hidden_ = 0;
  std::vector<float> weights_t_;
  std::vector<float> bias_;
};

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_LSTM_KERNEL_H_
