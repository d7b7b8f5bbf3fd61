// Social GAN (Gupta et al. 2018) with Deep Context Maps inputs: the
// generator, the discriminator and their building blocks. Follows
// /work/shared/docs/SGAN_REFERENCE.md with the released sgan-p sizes, minus
// the known bugs (docs/model.md lists them). CPU only, no batch norm.
//
// Shapes: O = obs_len, P = pred_len, T = O + P, B = agents, S = windows,
// F = map_features, p = patch_size. Positions are pixels; the networks see
// displacements divided by the agent's `scale` (TrajectoryBatch).
#ifndef DCM_PREDICTOR_SGAN_H_
#define DCM_PREDICTOR_SGAN_H_

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <tuple>
#include <vector>

#include "predictor/context_maps.h"
#include "predictor/generator_kernel.h"
#include "predictor/lstm_kernel.h"
#include "predictor/model_config.h"

namespace dcm::predictor {

// Returns absolute positions [..., T, B, 2] = start [B, 2] + cumsum_t rel
// [..., T, B, 2] (leading dimensions, e.g. K samples, pass through).
torch::Tensor RelativeToAbsolute(const torch::Tensor& rel,
                                 const torch::Tensor& start);

// Draws the generator noise for `batch`: [S, noise_dim] for NoiseMix::kGlobal,
// [B, noise_dim] for kPerAgent, from N(0,1) or U(-1,1). Without a generator
// the global torch generator is used. Undefined tensor when noise_dim == 0.
torch::Tensor SampleNoise(
    const ModelConfig& config, const TrajectoryBatch& batch,
    c10::optional<at::Generator> generator = c10::nullopt);

// Noise of K samples [K, rows, noise_dim] with sample 0 set to zero when
// config.mode_first_sample (the mode of both noise distributions); returned
// unchanged otherwise or when undefined.
torch::Tensor WithModeSample(const ModelConfig& config, torch::Tensor noise);

struct MapDecoderPOptions {
  int64_t map_features = 2;
  int64_t patch_size = 10;
  // Output channels of the pixelwise (1x1) ReLU convolutions (paper: 7,5,10).
  std::vector<int64_t> channels = {7, 5, 10};
  // Size of the embedding e_m.
  int64_t embedding_dim = 16;
};

// MapDecoder_P: patch C [N, F, p, p] -> e_m [N, embedding_dim]. Pixelwise
// (1x1) convs F->7->5->10 with ReLU (implemented as Linears over the channel
// axis: the same operator, faster), flattened (keeps where in the patch a
// feature is), then a Linear(10 p^2 -> embedding_dim) without activation.
class MapDecoderPImpl : public torch::nn::Module {
 public:
  explicit MapDecoderPImpl(MapDecoderPOptions options);
  // [N, F, p, p] -> [N, embedding_dim].
  torch::Tensor forward(const torch::Tensor& patches);
  // Sets the pixelwise layers' biases to 0 (done by G and D after their
  // Kaiming init): with small map values (std 0.1) a random bias would leave
  // about half the units dead at every pixel from the start.
  void ZeroPixelwiseBiases();

  // Whether the pixelwise layers fit the fused kernel (<= 64 channels).
  bool fused_pixelwise() const { return fused_pixelwise_; }
  // The pixelwise layers and out_ as plain floats (LibTorch's layouts).
  std::vector<LinearWeights> PixelLayers() const;
  LinearWeights OutLayer() const;

 private:
  // forward() without autograd (GradMode off, float patches): the pixelwise
  // layers in one fused pass per chunk of patches (no [N, p, p, C]
  // intermediates), then out_. Same function; rounding may differ from the
  // autograd path by float reassociation only.
  torch::Tensor ForwardNoGrad(const torch::Tensor& patches);

  MapDecoderPOptions options_;
  // All widths fit the fused kernel (<= 64 channels).
  bool fused_pixelwise_ = false;
  torch::nn::Sequential convs_{nullptr};
  torch::nn::Linear out_{nullptr};
};
TORCH_MODULE(MapDecoderP);

struct PoolHiddenNetOptions {
  int64_t embedding_dim = 16;
  int64_t hidden_dim = 32;     // size of the hidden states pooled
  int64_t mlp_hidden = 512;    // SGAN hard-codes 512
  int64_t bottleneck_dim = 8;  // output size
};

// SGAN's PoolHiddenNet, vectorised: for every ordered pair (i, j) of agents
// of the same window (j = i included), feat_ij = MLP([Emb((pos_j - pos_i) /
// scale_i), h_j]) with ReLU after both layers, pool_i = max_j feat_ij.
// Windows never see each other. The first Linear is affine in the
// embedding and h_j, and the embedding is a Linear, so its pre-activation
// is G rel_ij + HC_j with G [M, 2] and HC = W_h h + c computed per agent
// (docs/model.md): a pair costs a K = 2 product plus a gather, not an
// (E + H)-wide one. The parameters (names, shapes) are SGAN's. Without
// autograd the pairs run in cache-sized chunks.
class PoolHiddenNetImpl : public torch::nn::Module {
 public:
  explicit PoolHiddenNetImpl(PoolHiddenNetOptions options);
  // hidden [B, H], positions [B, 2] pixels, scale [B], seq_start_end [S, 2]
  // -> [B, bottleneck_dim].
  torch::Tensor forward(const torch::Tensor& hidden,
                        const torch::Tensor& positions,
                        const torch::Tensor& scale,
                        const torch::Tensor& seq_start_end);

  // spatial_embedding and the MLP's two Linears as plain floats.
  LinearWeights EmbeddingLayer() const;
  LinearWeights FirstLayer() const;
  LinearWeights SecondLayer() const;

 private:
  // The pairs after the per-agent part (GradMode off): hc [B, M], g_t
  // [2, M], rel [pairs, 2], pair indices -> [B, bottleneck].
  torch::Tensor PoolNoGrad(const torch::Tensor& hc, const torch::Tensor& g_t,
                           const torch::Tensor& rel, const torch::Tensor& i_idx,
                           const torch::Tensor& j_idx, int64_t b);

  PoolHiddenNetOptions options_;
  torch::nn::Linear spatial_embedding_{nullptr};
  torch::nn::Sequential mlp_{nullptr};
  // mlp_'s two Linears (layers 0 and 2 of the Sequential).
  std::shared_ptr<torch::nn::LinearImpl> first_;
  std::shared_ptr<torch::nn::LinearImpl> second_;
};
TORCH_MODULE(PoolHiddenNet);

// The generator G (options: the ModelConfig). Encoder input at every observed
// step t: concat(Linear(obs_rel_t / scale), MapDecoder_P(PatchSelection(
// M_scene, obs_abs_t))) (the map part only with use_maps), one LSTM; pooling
// once on the final hidden state at the last observed position
// (use_pooling); context MLP [H_enc (+P), mlp, H_dec - noise] with ReLUs;
// h0 = [ctx, z], c0 = 0; autoregressive decoder (LSTM cell + Linear(H_dec,
// 2)) fed with its own outputs, starting from the last observed
// displacement (with decoder_map_read also with MapDecoder_P of the patch at
// the position predicted so far). Outputs are multiplied by scale (pixels).
class TrajectoryGeneratorImpl : public torch::nn::Module {
 public:
  explicit TrajectoryGeneratorImpl(const ModelConfig& config);

  // batch: obs_abs, obs_rel, scene, scale, seq_start_end are read (pred_* are
  // not). maps: required iff config.use_maps (nullptr otherwise; throws
  // c10::Error if null when needed). noise: [S, noise_dim] (kGlobal) or
  // [B, noise_dim] (kPerAgent); undefined -> SampleNoise from the global
  // generator. Returns pred_rel [P, B, 2] in pixels.
  torch::Tensor forward(const TrajectoryBatch& batch, ContextMapsImpl* maps,
                        torch::Tensor noise = {});

  // K samples in one pass: the encoder, the map reads of the observed steps,
  // pooling and the context MLP run once; the decoder runs over K x B rows
  // (row k * B + b is sample k of agent b). noise: [K, S or B, noise_dim],
  // undefined -> K draws of SampleNoise from the global generator. With
  // noise_dim == 0 every sample is the same. Returns pred_rel [K, P, B, 2]
  // pixels; sample k equals forward(batch, maps, noise[k]) up to float
  // reassociation in the matrix products.
  torch::Tensor ForwardSamples(const TrajectoryBatch& batch,
                               ContextMapsImpl* maps, int64_t num_samples,
                               torch::Tensor noise = {});

  const ModelConfig& config() const { return config_; }

  // Whether ForwardSamples under c10::InferenceMode runs as one
  // GeneratorKernel call (every config but decoder_map_read, given widths
  // the kernels take).
  bool RunsWholeKernel();

 private:
  // MapDecoder_P(PatchSelection(M_scene[n], centres[n])) -> [N, E_m], with
  // map_predictor_grad applied to the maps' gradient.
  torch::Tensor EmbedMap(const ContextMapsImpl& maps,
                         const torch::Tensor& scene,
                         const torch::Tensor& centres);

  // The inference kernels, built from the parameters they copy; key: each
  // parameter's (TensorImpl, data, version counter). With `whole` the entire
  // pass runs as one GeneratorKernel call; otherwise (decoder_map_read) the
  // LibTorch pass runs its encoder through `encoder`.
  struct InferenceKernels {
    std::vector<std::tuple<const void*, const void*, int64_t>> key;
    std::optional<LstmKernel> encoder;
    std::optional<GeneratorKernel> whole;
  };
  // The whole pass through kernels.whole (InferenceMode, inputs checked
  // here); nullopt when the maps are not plain float [F, H, W] tensors.
  std::optional<torch::Tensor> ForwardWhole(const GeneratorKernel& kernel,
                                            const TrajectoryBatch& batch,
                                            ContextMapsImpl* maps, int64_t k,
                                            const torch::Tensor& noise);
  // The GeneratorKernel's copy of the parameters, or nullopt when a part
  // does not fit it (decoder_map_read, widths the kernels do not take).
  std::optional<GeneratorKernel> BuildWholeKernel(
      const std::optional<LstmKernel>& encoder,
      const std::optional<LstmKernel>& decoder) const;
  // The kernels for the current parameters: built on first use under
  // InferenceMode and again only after a parameter changed, so predictions
  // do not re-copy the weights every call. Thread-safe.
  std::shared_ptr<const InferenceKernels> Kernels();

  ModelConfig config_;
  // Every parameter, the kernels' key (taken once the constructor has
  // registered them: loading and optimisers write them in place).
  std::vector<torch::Tensor> kernel_params_;
  std::mutex kernels_mu_;
  std::shared_ptr<const InferenceKernels> kernels_;  // guarded by kernels_mu_
  torch::nn::Linear enc_embedding_{nullptr};
  MapDecoderP map_decoder_{nullptr};
  torch::nn::LSTM encoder_{nullptr};
  PoolHiddenNet pool_{nullptr};
  torch::nn::Sequential context_mlp_{nullptr};
  torch::nn::Linear dec_embedding_{nullptr};
  torch::nn::LSTMCell decoder_{nullptr};
  torch::nn::Linear hidden2pos_{nullptr};
};
TORCH_MODULE(TrajectoryGenerator);

// The discriminator D (options: the ModelConfig). Encoder over the full
// sequence: input per step concat(Linear(traj_rel_t / scale),
// MapDecoder_P'(patch at traj_abs_t)) with its OWN MapDecoder_P instance
// (docs/model.md says why) reading the maps DETACHED; LSTM(hidden 48);
// optional PoolHiddenNet at the first position (disc_pooling); classifier
// Linear(h, mlp) + ReLU + Linear(mlp, 1), linear logit (no final ReLU).
class TrajectoryDiscriminatorImpl : public torch::nn::Module {
 public:
  explicit TrajectoryDiscriminatorImpl(const ModelConfig& config);

  // traj_abs, traj_rel: [T, B, 2] pixels (observed then real or predicted;
  // rel_0 = 0). batch: scene, scale, seq_start_end are read. maps: required
  // iff use_maps; never receives gradient from D. Returns logits [B].
  torch::Tensor forward(const torch::Tensor& traj_abs,
                        const torch::Tensor& traj_rel,
                        const TrajectoryBatch& batch, ContextMapsImpl* maps);

 private:
  ModelConfig config_;
  torch::nn::Linear embedding_{nullptr};
  MapDecoderP map_decoder_{nullptr};
  torch::nn::LSTM encoder_{nullptr};
  PoolHiddenNet pool_{nullptr};
  torch::nn::Sequential classifier_{nullptr};
};
TORCH_MODULE(TrajectoryDiscriminator);

// Helpers for the trainer: the full sequences the discriminator reads.
// Real: cat(obs, pred) of the batch. Fake: cat(obs_rel, pred_rel) and its
// absolute positions from obs_abs[0]. Both [T, B, 2].
torch::Tensor FullRealAbs(const TrajectoryBatch& batch);
torch::Tensor FullRealRel(const TrajectoryBatch& batch);
torch::Tensor FullFakeRel(const TrajectoryBatch& batch,
                          const torch::Tensor& pred_rel);
torch::Tensor FullFakeAbs(const TrajectoryBatch& batch,
                          const torch::Tensor& pred_rel);

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_SGAN_H_
