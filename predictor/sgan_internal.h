// Helpers shared by the generator's LibTorch pass (sgan.cc) and its
// inference kernels (generator_inference.cc). Not part of the API.
#ifndef DCM_PREDICTOR_SGAN_INTERNAL_H_
#define DCM_PREDICTOR_SGAN_INTERNAL_H_

#include <torch/torch.h>

#include "predictor/generator_kernel.h"
#include "predictor/lstm_kernel.h"

namespace dcm::predictor::internal {

// A Linear's parameters as plain floats (LibTorch's layout).
LinearWeights CopyLinear(const torch::nn::LinearImpl& linear);

// Whether the generator runs its inference kernels: under
// c10::InferenceMode (serving, evaluation, validation), not under a plain
// NoGradGuard (generator_inference.cc says why).
bool UseInferenceKernels();

// Final hidden state [B, H] of the kernel's LSTM over x [T, B, I] from the
// zero state: what nn::LSTM's h_n gives for one layer.
torch::Tensor LastHidden(const LstmKernel& kernel, const torch::Tensor& x);

}  // namespace dcm::predictor::internal

#endif  // DCM_PREDICTOR_SGAN_INTERNAL_H_
