// GeneratorKernel: the generator's whole inference pass on plain floats --
// TrajectoryGenerator::ForwardSamples under c10::InferenceMode for models
// whose decoder does not read the map (every row of Table I but the
// decoder_map_read variant): patch reads, MapDecoder_P, the encoder LSTM,
// PoolHiddenNet, the context MLP and the K-sample decoder in one call.
//
// Why hand-written: with the LSTMs already in LstmKernel, a one-agent
// prediction was still ~125 LibTorch operators (patch corners, pooling
// index arithmetic, concatenations, small Linears), and their dispatch and
// allocation cost more than their arithmetic: dcm-bench predict 1x1 spent
// 56% of its time in libtorch/libc10 and 12% in malloc, and a call after
// 20 ms idle (a 50 req/s server) took 0.22 ms against 0.13 ms back to back
// (the operators' code and data fall out of the caches). Here the pass is a
// few loops over preallocated rows. Same function as the LibTorch modules
// (sgan.h documents it); results differ by float rounding only (summation
// order, LstmKernel's exp): GeneratorTest.WholeKernelEqualsTheAutogradPath.
//
// Thread-compatible: Forward is const and may run concurrently.
#ifndef DCM_PREDICTOR_GENERATOR_KERNEL_H_
#define DCM_PREDICTOR_GENERATOR_KERNEL_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "predictor/lstm_kernel.h"

namespace dcm::predictor {

// y = W x + b in LibTorch's Linear layout: weight [out, in] row-major, bias
// [out] (empty: no bias).
struct LinearWeights {
  std::vector<float> weight;
  std::vector<float> bias;
  int64_t in = 0;
  int64_t out = 0;
};

// MapDecoder_P's pixelwise (1x1) ReLU layers on n patches: x [n][f][pixels]
// -> y [n][c_out][pad] with pad = pixels rounded up to 8 (the pad lanes hold
// values computed from zero inputs). Every layer's `in` is the previous
// one's `out` (the first's is f); all widths <= kMaxPixelChannels.
constexpr int64_t kMaxPixelChannels = 64;
int64_t PixelPad(int64_t pixels);
void PixelwiseMlp(const float* x, int64_t n, int64_t f, int64_t pixels,
                  const std::vector<LinearWeights>& layers, float* y);

// Everything the pass reads, copied from the generator's parameters.
struct GeneratorKernelWeights {
  int64_t obs_len = 0;
  int64_t pred_len = 0;
  LinearWeights enc_embedding;  // 2 -> E
  // MapDecoder_P (use_maps): patch_size x patch_size reads spaced
  // patch_stride pixels apart, pixelwise ReLU layers, then `map_out` in
  // LibTorch's layout (input index pixel * C + channel).
  bool use_maps = false;
  int64_t map_features = 0;
  int64_t patch_size = 0;
  int64_t patch_stride = 1;
  std::vector<LinearWeights> map_pixel_layers;
  LinearWeights map_out;
  // encoder LSTM over [E (+ E_m)] inputs.
  std::optional<LstmKernel> encoder;
  // PoolHiddenNet (use_pooling): spatial embedding 2 -> E, then
  // [E + H] -> M (ReLU) -> P (ReLU), max over the window.
  bool use_pooling = false;
  LinearWeights pool_embedding;
  LinearWeights pool_first;
  LinearWeights pool_second;
  // Linear + ReLU layers: [H (+ P)] -> ... -> H_dec - noise_dim.
  std::vector<LinearWeights> context_mlp;
  int64_t noise_dim = 0;
  bool noise_global = true;  // one draw per window (else per agent)
  // The decoder cell with dec_embedding folded into its input layer (input
  // = the last displacement, 2 floats), then hidden2pos.
  std::optional<LstmKernel> decoder;
  LinearWeights hidden2pos;
  bool residual_decoder = false;
};

// One scene's map [features, height, width] row-major floats.
struct MapView {
  const float* data = nullptr;
  int64_t height = 0;
  int64_t width = 0;
};

struct GeneratorKernelInput {
  int64_t agents = 0;                  // B
  int64_t windows = 0;                 // S
  int64_t samples = 1;                 // K
  const float* obs_rel = nullptr;      // [O, B, 2] pixels
  const float* obs_abs = nullptr;      // [O, B, 2] pixels
  const float* map_centres = nullptr;  // [O, B, 2] pixels: where maps are read
  const float* scale = nullptr;        // [B]
  const int64_t* seq_start_end = nullptr;  // [S, 2], contiguous, in order
  const MapView* maps = nullptr;           // per scene (use_maps)
  const int64_t* scene = nullptr;          // [B] index into maps (use_maps)
  const float* noise = nullptr;            // [K, S or B, noise_dim]
};

class GeneratorKernel {
 public:
  // Requires weights.encoder and weights.decoder, consistent sizes (checked
  // by the caller that copies them from the modules).
  explicit GeneratorKernel(GeneratorKernelWeights weights);

  // pred_rel [K, P, B, 2] pixels, as ForwardSamples returns. The input is
  // trusted (the generator checks it).
  void Forward(const GeneratorKernelInput& in, float* pred_rel) const;

 private:
  // Linear layers with the weight transposed and the outputs padded to
  // multiples of 8: wt [in][out_pad], bias [out_pad].
  struct Dense {
    std::vector<float> wt;
    std::vector<float> bias;
    int64_t in = 0;
    int64_t out = 0;
    int64_t out_pad = 0;
  };
  static Dense MakeDense(const LinearWeights& l);

  // The pass's stages over one thread's buffers.
  struct Scratch;
  // rel = obs_rel / scale and the encoder inputs [enc_embedding(rel),
  // MapDecoder_P(patch)] per observed step and agent.
  void EncoderInputs(const GeneratorKernelInput& in, Scratch& s) const;
  // The encoder LSTM from the zero state (h_enc in s.state).
  void Encode(const GeneratorKernelInput& in, Scratch& s) const;
  // [h_enc, pool] through the context MLP: [B][H_dec - noise_dim].
  const float* Context(const GeneratorKernelInput& in, Scratch& s) const;
  // The K-sample decoder: pred_rel [K, P, B, 2] pixels.
  void Decode(const GeneratorKernelInput& in, Scratch& s, const float* ctx,
              float* pred_rel) const;

  // The sizes, flags, pixelwise layers, LSTMs and hidden2pos; the other
  // Linears are kept only as the Dense copies below.
  GeneratorKernelWeights w_;
  Dense enc_embedding_;
  Dense map_out_;      // input index channel * pad + pixel (pad rows are 0)
  Dense pool_hidden_;  // h -> W_h h + (W_e a + b1)
  std::vector<float> pool_g_;  // [2][M]: G^T, G = W_e A
  Dense pool_second_;
  std::vector<Dense> context_mlp_;
};

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_GENERATOR_KERNEL_H_
