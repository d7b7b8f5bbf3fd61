#include "predictor/sgan.h"

#include <algorithm>
#include <cstring>
#include <optional>
#include <tuple>
#include <utility>

#include "predictor/lstm_kernel.h"
#include "predictor/sgan_internal.h"

namespace dcm::predictor {
namespace {

using internal::CopyLinear;
using internal::LastHidden;
using internal::UseInferenceKernels;

namespace nn = torch::nn;

// SGAN's make_mlp without batch norm/dropout: Linear + ReLU for every layer,
// except that the last ReLU is dropped when `last_linear` (the discriminator's
// logit, gotcha G1).
nn::Sequential MakeMlp(const std::vector<int64_t>& dims, bool last_linear) {
  nn::Sequential seq;
  for (size_t k = 0; k + 1 < dims.size(); ++k) {
    seq->push_back(nn::Linear(dims[k], dims[k + 1]));
    if (!(last_linear && k + 2 == dims.size())) seq->push_back(nn::ReLU());
  }
  return seq;
}

// SGAN's init_weights: kaiming_normal_ (fan_in, ReLU gain) on every Linear
// weight; biases, convolutions and LSTMs keep the LibTorch defaults.
void KaimingInitLinears(nn::Module& module) {
  torch::NoGradGuard no_grad;
  for (const auto& m : module.modules(/*include_self=*/false)) {
    if (auto* linear = m->as<nn::Linear>()) {
      nn::init::kaiming_normal_(linear->weight);
    }
  }
}

// [B] window index of every agent.
torch::Tensor WindowOfAgent(const torch::Tensor& seq_start_end) {
  const torch::Tensor n =
      seq_start_end.select(1, 1) - seq_start_end.select(1, 0);
  return torch::arange(seq_start_end.size(0), torch::kLong)
      .repeat_interleave(n);
}

// [1, B, 1] view of scale for broadcasting over [T, B, 2].
torch::Tensor ScaleView(const torch::Tensor& scale) {
  return scale.to(torch::kFloat).view({1, -1, 1});
}

}  // namespace

torch::Tensor RelativeToAbsolute(const torch::Tensor& rel,
                                 const torch::Tensor& start) {
  TORCH_CHECK(rel.dim() >= 3 && rel.size(-1) == 2,
              "RelativeToAbsolute: rel must be [..., T, B, 2]");
  TORCH_CHECK(start.dim() == 2 && start.size(0) == rel.size(-2),
              "RelativeToAbsolute: start must be [B, 2]");
  return torch::cumsum(rel, rel.dim() - 3) + start;
}

torch::Tensor SampleNoise(const ModelConfig& config,
                          const TrajectoryBatch& batch,
                          c10::optional<at::Generator> generator) {
  if (config.noise_dim == 0) return {};
  const int64_t rows = config.noise_mix == NoiseMix::kGlobal
                           ? batch.num_windows()
                           : batch.num_agents();
  const std::vector<int64_t> shape = {rows, config.noise_dim};
  if (config.noise_type == NoiseType::kGaussian) {
    return torch::randn(shape, generator, torch::kFloat);
  }
  return torch::rand(shape, generator, torch::kFloat) * 2.0 - 1.0;
}

torch::Tensor WithModeSample(const ModelConfig& config, torch::Tensor noise) {
  if (!config.mode_first_sample || !noise.defined() || noise.size(0) == 0)
    return noise;
  noise = noise.clone();
  noise[0].zero_();
  return noise;
}

// ---------------------------------------------------------------------------
MapDecoderPImpl::MapDecoderPImpl(MapDecoderPOptions options)
    : options_(std::move(options)) {
  TORCH_CHECK(!options_.channels.empty(),
              "MapDecoderP: channels must not be empty");
  // A 1x1 convolution is a Linear over the channel axis applied at every
  // pixel; as a Linear on [N, p, p, C] it runs ~10x faster on CPU than
  // mkldnn's convolution for these few channels (docs/model.md).
  nn::Sequential convs;
  int64_t in = options_.map_features;
  for (int64_t out : options_.channels) {
    convs->push_back(nn::Linear(in, out));
    convs->push_back(nn::ReLU());
    in = out;
  }
  convs_ = register_module("convs", convs);
  fused_pixelwise_ = options_.map_features <= kMaxPixelChannels;
  for (int64_t c : options_.channels)
    fused_pixelwise_ = fused_pixelwise_ && c <= kMaxPixelChannels;
  out_ = register_module(
      "out", nn::Linear(in * options_.patch_size * options_.patch_size,
                        options_.embedding_dim));
}

void MapDecoderPImpl::ZeroPixelwiseBiases() {
  torch::NoGradGuard no_grad;
  for (const auto& m : convs_->modules(/*include_self=*/false)) {
    if (auto* linear = m->as<nn::Linear>()) nn::init::zeros_(linear->bias);
  }
}

torch::Tensor MapDecoderPImpl::forward(const torch::Tensor& patches) {
  TORCH_CHECK(patches.dim() == 4 && patches.size(1) == options_.map_features &&
                  patches.size(2) == options_.patch_size &&
                  patches.size(3) == options_.patch_size,
              "MapDecoderP: expected [N, ", options_.map_features, ", ",
              options_.patch_size, ", ", options_.patch_size, "] patches");
  if (!torch::GradMode::is_enabled() &&
      patches.scalar_type() == torch::kFloat && fused_pixelwise_) {
    return ForwardNoGrad(patches);
  }
  return out_(convs_->forward(patches.permute({0, 2, 3, 1})).flatten(1));
}

torch::Tensor MapDecoderPImpl::ForwardNoGrad(const torch::Tensor& patches) {
  const int64_t n = patches.size(0);
  const int64_t f = options_.map_features;
  const int64_t pixels = options_.patch_size * options_.patch_size;
  const int64_t pad = PixelPad(pixels);
  const std::vector<LinearWeights> layers = PixelLayers();
  const int64_t c_out = layers.back().out;
  const int64_t e = options_.embedding_dim;
  // out_ reads [pixel][channel]; the kernel writes [channel][pad]: permute
  // its weight once and give the pad columns weight 0 (exact).
  const torch::Tensor w =
      torch::constant_pad_nd(
          out_->weight.view({e, pixels, c_out}).permute({0, 2, 1}),
          {0, pad - pixels})
          .reshape({e, c_out * pad})
          .t();
  const torch::Tensor x = patches.contiguous();
  torch::Tensor result = torch::empty({n, e}, patches.options());
  // Chunks keep the [chunk, c_out * pad] features in cache.
  constexpr int64_t kChunk = 128;
  torch::Tensor features =
      torch::empty({std::min(n, kChunk), c_out * pad}, patches.options());
  for (int64_t n0 = 0; n0 < n; n0 += kChunk) {
    const int64_t m = std::min(kChunk, n - n0);
    torch::Tensor fm = features.narrow(0, 0, m);
    PixelwiseMlp(x.data_ptr<float>() + n0 * f * pixels, m, f, pixels, layers,
                 fm.data_ptr<float>());
    torch::Tensor rows = result.narrow(0, n0, m);
    torch::addmm_out(rows, out_->bias, fm, w);
  }
  return result;
}

std::vector<LinearWeights> MapDecoderPImpl::PixelLayers() const {
  std::vector<LinearWeights> layers;
  for (const auto& m : convs_->modules(/*include_self=*/false)) {
    if (auto* linear = m->as<nn::Linear>())
      layers.push_back(CopyLinear(*linear));
  }
  return layers;
}

LinearWeights MapDecoderPImpl::OutLayer() const { return CopyLinear(*out_); }

// ---------------------------------------------------------------------------
PoolHiddenNetImpl::PoolHiddenNetImpl(PoolHiddenNetOptions options)
    : options_(options) {
  spatial_embedding_ = register_module("spatial_embedding",
                                       nn::Linear(2, options_.embedding_dim));
  mlp_ = register_module("mlp_pre_pool",
                         MakeMlp({options_.embedding_dim + options_.hidden_dim,
                                  options_.mlp_hidden, options_.bottleneck_dim},
                                 /*last_linear=*/false));
  first_ = mlp_->ptr<nn::LinearImpl>(0);
  second_ = mlp_->ptr<nn::LinearImpl>(2);
}

torch::Tensor PoolHiddenNetImpl::forward(const torch::Tensor& hidden,
                                         const torch::Tensor& positions,
                                         const torch::Tensor& scale,
                                         const torch::Tensor& seq_start_end) {
  const int64_t b = hidden.size(0);
  TORCH_CHECK(hidden.dim() == 2 && hidden.size(1) == options_.hidden_dim,
              "PoolHiddenNet: hidden must be [B, ", options_.hidden_dim, "]");
  TORCH_CHECK(
      positions.dim() == 2 && positions.size(0) == b && scale.size(0) == b,
      "PoolHiddenNet: positions [B, 2] and scale [B] expected");
  // Ragged n x n grid per window: pair k = (i, j), grouped by i; for agent i
  // of window w, j runs over [start_w, end_w).
  const torch::Tensor starts = seq_start_end.select(1, 0);
  const torch::Tensor sizes = seq_start_end.select(1, 1) - starts;
  const torch::Tensor window = WindowOfAgent(seq_start_end);  // [B]
  TORCH_CHECK(window.size(0) == b,
              "PoolHiddenNet: seq_start_end does not cover B agents");
  const torch::Tensor n_i = sizes.index_select(0, window);       // [B]
  const torch::Tensor start_i = starts.index_select(0, window);  // [B]
  const torch::Tensor i_idx =
      torch::arange(b, torch::kLong).repeat_interleave(n_i);
  const torch::Tensor first_pair = torch::cumsum(n_i, 0) - n_i;  // [B]
  const torch::Tensor j_idx = start_i.index_select(0, i_idx) +
                              (torch::arange(i_idx.size(0), torch::kLong) -
                               first_pair.index_select(0, i_idx));
  const torch::Tensor rel =
      (positions.index_select(0, j_idx) - positions.index_select(0, i_idx)) /
      scale.index_select(0, i_idx).unsqueeze(1);  // [pairs, 2]
  // First layer, decomposed (exact algebra; docs/model.md): with W1 =
  // [W_e | W_h] and the embedding A rel + a,
  //   W1 [A rel + a; h_j] + b1 = G rel + HC_j,
  //   G = W_e A [M, 2],  HC_j = W_h h_j + (W_e a + b1) [B, M] per agent,
  // so a pair costs a K = 2 product instead of K = E + H.
  const int64_t e = options_.embedding_dim;
  const torch::Tensor& w1 = first_->weight;  // [M, E + H]
  const torch::Tensor w_e = w1.narrow(1, 0, e);
  const torch::Tensor g_t =
      torch::mm(w_e, spatial_embedding_->weight).t();  // [2, M]
  const torch::Tensor c = torch::addmv(first_->bias, w_e,
                                       spatial_embedding_->bias);  // [M]
  const torch::Tensor hc =
      torch::addmm(c, hidden, w1.narrow(1, e, options_.hidden_dim).t());
  const int64_t p = options_.bottleneck_dim;
  if (!torch::GradMode::is_enabled()) {
    return PoolNoGrad(hc, g_t, rel, i_idx, j_idx, b);
  }
  const torch::Tensor pre = torch::addmm(hc.index_select(0, j_idx), rel, g_t);
  const torch::Tensor feat = torch::relu(second_->forward(torch::relu(pre)));
  return torch::zeros({b, p}, feat.options())
      .scatter_reduce(0, i_idx.unsqueeze(1).expand({-1, p}), feat, "amax",
                      /*include_self=*/false);
}

LinearWeights PoolHiddenNetImpl::EmbeddingLayer() const {
  return CopyLinear(*spatial_embedding_);
}
LinearWeights PoolHiddenNetImpl::FirstLayer() const {
  return CopyLinear(*first_);
}
LinearWeights PoolHiddenNetImpl::SecondLayer() const {
  return CopyLinear(*second_);
}

torch::Tensor PoolHiddenNetImpl::PoolNoGrad(const torch::Tensor& hc,
                                            const torch::Tensor& g_t,
                                            const torch::Tensor& rel,
                                            const torch::Tensor& i_idx,
                                            const torch::Tensor& j_idx,
                                            int64_t b) {
  // Pairs in chunks whose [chunk, M] activations stay in cache (and are not
  // fresh pages every call). The features are ReLU outputs (>= 0) and every
  // agent pairs with itself, so a max that includes the initial zeros equals
  // the max over its pairs alone: chunks may split an agent's pairs.
  const int64_t p = options_.bottleneck_dim;
  const int64_t pairs = rel.size(0);
  constexpr int64_t kChunk = 512;
  const int64_t rows = std::min(pairs, kChunk);
  torch::Tensor pre = torch::empty({rows, hc.size(1)}, hc.options());
  torch::Tensor feat = torch::empty({rows, p}, hc.options());
  torch::Tensor out = torch::zeros({b, p}, hc.options());
  const torch::Tensor w2_t = second_->weight.t();
  for (int64_t k0 = 0; k0 < pairs; k0 += kChunk) {
    const int64_t m = std::min(kChunk, pairs - k0);
    torch::Tensor pm = pre.narrow(0, 0, m);
    torch::index_select_out(pm, hc, 0, j_idx.narrow(0, k0, m));
    pm.addmm_(rel.narrow(0, k0, m), g_t).relu_();
    torch::Tensor fm = feat.narrow(0, 0, m);
    torch::addmm_out(fm, second_->bias, pm, w2_t).relu_();
    out.scatter_reduce_(0, i_idx.narrow(0, k0, m).unsqueeze(1).expand({-1, p}),
                        fm, "amax", /*include_self=*/true);
  }
  return out;
}

namespace {

// The paper's MapDecoder_P sizes ([7, 5, 10] pixelwise features), shared by
// the generator and the discriminator (each has its own instance).
MapDecoderPOptions MapDecoderOptions(const ModelConfig& c) {
  return MapDecoderPOptions{.map_features = c.map_features,
                            .patch_size = c.patch_size,
                            .channels = {7, 5, 10},
                            .embedding_dim = c.map_embedding_dim};
}

}  // namespace

// ---------------------------------------------------------------------------
TrajectoryGeneratorImpl::TrajectoryGeneratorImpl(const ModelConfig& config)
    : config_(config) {
  const ModelConfig& c = config_;
  enc_embedding_ =
      register_module("enc_embedding", nn::Linear(2, c.embedding_dim));
  int64_t enc_in = c.embedding_dim;
  if (c.use_maps) {
    map_decoder_ =
        register_module("map_decoder", MapDecoderP(MapDecoderOptions(c)));
    enc_in += c.map_embedding_dim;
  }
  encoder_ = register_module(
      "encoder", nn::LSTM(nn::LSTMOptions(enc_in, c.encoder_hidden)));
  int64_t ctx_in = c.encoder_hidden;
  if (c.use_pooling) {
    pool_ = register_module("pool", PoolHiddenNet(PoolHiddenNetOptions{
                                        .embedding_dim = c.embedding_dim,
                                        .hidden_dim = c.encoder_hidden,
                                        .mlp_hidden = c.pool_hidden,
                                        .bottleneck_dim = c.bottleneck_dim}));
    ctx_in += c.bottleneck_dim;
  }
  context_mlp_ = register_module(
      "context_mlp",
      MakeMlp({ctx_in, c.mlp_dim, c.decoder_hidden - c.noise_dim},
              /*last_linear=*/false));
  dec_embedding_ =
      register_module("dec_embedding", nn::Linear(2, c.embedding_dim));
  const bool decoder_reads_map = c.use_maps && c.decoder_map_read;
  const int64_t dec_in =
      c.embedding_dim + (decoder_reads_map ? c.map_embedding_dim : 0);
  decoder_ = register_module(
      "decoder", nn::LSTMCell(nn::LSTMCellOptions(dec_in, c.decoder_hidden)));
  hidden2pos_ = register_module("hidden2pos", nn::Linear(c.decoder_hidden, 2));
  KaimingInitLinears(*this);
  if (map_decoder_) map_decoder_->ZeroPixelwiseBiases();
  if (c.residual_decoder) {
    // Start at constant velocity: the first steps learn only corrections.
    torch::NoGradGuard no_grad;
    hidden2pos_->weight.zero_();
    hidden2pos_->bias.zero_();
  }
  kernel_params_ = parameters(/*recurse=*/true);
}

torch::Tensor TrajectoryGeneratorImpl::EmbedMap(const ContextMapsImpl& maps,
                                                const torch::Tensor& scene,
                                                const torch::Tensor& centres) {
  const ModelConfig& c = config_;
  torch::Tensor patches = maps.Select(scene, centres, c.patch_size,
                                      /*detach=*/false, c.patch_stride);
  if (c.map_predictor_grad < 1.0 && patches.requires_grad()) {
    // Same values; the maps get map_predictor_grad x the gradient.
    const torch::Tensor held = patches.detach();
    patches = c.map_predictor_grad == 0.0
                  ? held
                  : held + c.map_predictor_grad * (patches - held);
  }
  return map_decoder_(patches);
}

torch::Tensor TrajectoryGeneratorImpl::forward(const TrajectoryBatch& batch,
                                               ContextMapsImpl* maps,
                                               torch::Tensor noise) {
  if (config_.noise_dim > 0 && !noise.defined())
    noise = SampleNoise(config_, batch);
  return ForwardSamples(batch, maps, 1,
                        noise.defined() ? noise.unsqueeze(0) : noise)
      .select(0, 0);
}

torch::Tensor TrajectoryGeneratorImpl::ForwardSamples(
    const TrajectoryBatch& batch, ContextMapsImpl* maps, int64_t num_samples,
    torch::Tensor noise) {
  const ModelConfig& c = config_;
  const int64_t o = batch.obs_rel.size(0);
  const int64_t b = batch.obs_rel.size(1);
  const int64_t k = num_samples;
  TORCH_CHECK(o == c.obs_len, "TrajectoryGenerator: obs_rel has ", o,
              " steps, config obs_len ", c.obs_len);
  TORCH_CHECK(k >= 1, "TrajectoryGenerator: num_samples must be >= 1");
  if (c.noise_dim > 0) {
    const int64_t rows =
        c.noise_mix == NoiseMix::kGlobal ? batch.num_windows() : b;
    if (!noise.defined()) {
      std::vector<torch::Tensor> draws;
      for (int64_t i = 0; i < k; ++i) draws.push_back(SampleNoise(c, batch));
      noise = torch::stack(draws);
    }
    TORCH_CHECK(noise.dim() == 3 && noise.size(0) == k &&
                    noise.size(1) == rows && noise.size(2) == c.noise_dim,
                "TrajectoryGenerator: noise must be [", k, ", ", rows, ", ",
                c.noise_dim, "]");
  }
  const std::shared_ptr<const InferenceKernels> kernels =
      UseInferenceKernels() ? Kernels() : nullptr;
  if (kernels && kernels->whole) {
    std::optional<torch::Tensor> out =
        ForwardWhole(*kernels->whole, batch, maps, k, noise);
    if (out) return *std::move(out);
  }
  const torch::Tensor scale = ScaleView(batch.scale);  // [1, B, 1]
  const torch::Tensor rel = batch.obs_rel / scale;     // [O, B, 2]
  torch::Tensor enc_in = enc_embedding_(rel);          // [O, B, E]
  if (c.use_maps) {
    TORCH_CHECK(maps != nullptr,
                "TrajectoryGenerator: use_maps needs the ContextMaps");
    const torch::Tensor at = batch.patch_offset.defined()
                                 ? batch.obs_abs + batch.patch_offset
                                 : batch.obs_abs;
    const torch::Tensor e_m =
        EmbedMap(*maps, batch.scene.repeat({o}), at.reshape({o * b, 2}))
            .view({o, b, c.map_embedding_dim});
    enc_in = torch::cat({enc_in, e_m}, 2);
  }
  // Final hidden state [1, B, H] -> [B, H] with select (never squeeze: B may be
  // 1).
  const torch::Tensor h_enc =
      kernels && kernels->encoder
          ? LastHidden(*kernels->encoder, enc_in)
          : std::get<0>(std::get<1>(encoder_->forward(enc_in))).select(0, 0);
  torch::Tensor ctx_in = h_enc;
  if (c.use_pooling) {
    ctx_in = torch::cat(
        {h_enc, pool_(h_enc, batch.obs_abs.select(0, o - 1),
                      batch.scale.to(torch::kFloat), batch.seq_start_end)},
        1);
  }
  const torch::Tensor ctx = context_mlp_->forward(ctx_in);  // [B, H_dec - z]
  // Every per-agent tensor below is [K * B, ...], sample-major.
  const auto per_sample = [k](const torch::Tensor& t) {
    if (k == 1) return t;
    std::vector<int64_t> reps(static_cast<size_t>(t.dim()), 1);
    reps[0] = k;
    return t.repeat(reps);
  };
  torch::Tensor h = per_sample(ctx);
  if (c.noise_dim > 0) {
    torch::Tensor z = noise.to(torch::kFloat);
    if (c.noise_mix == NoiseMix::kGlobal)
      z = z.index_select(1, WindowOfAgent(batch.seq_start_end));
    h = torch::cat({h, z.reshape({k * b, c.noise_dim})}, 1);
  }
  torch::Tensor cell = torch::zeros_like(h);
  torch::Tensor step = per_sample(rel.select(0, o - 1));  // [K B, 2] normalised
  const torch::Tensor out_scale = per_sample(batch.scale.to(torch::kFloat)
                                                 .unsqueeze(1));  // [K B, 1]
  // decoder_map_read: the decoder reads the map where the prediction has
  // got to (pixels; the last observed position before the first step).
  // PatchSelection rounds the position, so no gradient flows into it.
  const bool read_map = c.use_maps && c.decoder_map_read;
  torch::Tensor position, scene;
  if (read_map) {
    position = per_sample(batch.obs_abs.select(0, o - 1));  // [K B, 2] pixels
    scene = k == 1 ? batch.scene : batch.scene.repeat({k});
  }
  auto decoder_input = [&](const torch::Tensor& s) {
    if (!read_map) return dec_embedding_(s);
    return torch::cat(
        {dec_embedding_(s), EmbedMap(*maps, scene, position.detach())}, 1);
  };
  torch::Tensor input = decoder_input(step);
  std::vector<torch::Tensor> out;
  out.reserve(c.pred_len);
  for (int t = 0; t < c.pred_len; ++t) {
    std::tie(h, cell) = decoder_->forward(input, std::make_tuple(h, cell));
    step = c.residual_decoder ? step + hidden2pos_(h) : hidden2pos_(h);
    out.push_back(step);
    if (t + 1 == c.pred_len) break;
    if (read_map) position = position + step * out_scale;
    input = decoder_input(step);
  }
  // [P, K B, 2] -> [K, P, B, 2] pixels.
  return (torch::stack(out) * out_scale.unsqueeze(0))
      .view({c.pred_len, k, b, 2})
      .permute({1, 0, 2, 3});
}

// ---------------------------------------------------------------------------
TrajectoryDiscriminatorImpl::TrajectoryDiscriminatorImpl(
    const ModelConfig& config)
    : config_(config) {
  const ModelConfig& c = config_;
  embedding_ =
      register_module("embedding", nn::Linear(2, c.disc_embedding_dim));
  int64_t enc_in = c.disc_embedding_dim;
  if (c.use_maps) {
    map_decoder_ =
        register_module("map_decoder", MapDecoderP(MapDecoderOptions(c)));
    enc_in += c.map_embedding_dim;
  }
  encoder_ = register_module("encoder",
                             nn::LSTM(nn::LSTMOptions(enc_in, c.disc_hidden)));
  if (c.disc_pooling) {
    pool_ = register_module("pool", PoolHiddenNet(PoolHiddenNetOptions{
                                        .embedding_dim = c.disc_embedding_dim,
                                        .hidden_dim = c.disc_hidden,
                                        .mlp_hidden = c.pool_hidden,
                                        .bottleneck_dim = c.disc_hidden}));
  }
  classifier_ = register_module(
      "classifier",
      MakeMlp({c.disc_hidden, c.disc_mlp_dim, 1}, /*last_linear=*/true));
  KaimingInitLinears(*this);
  if (map_decoder_) map_decoder_->ZeroPixelwiseBiases();
}

torch::Tensor TrajectoryDiscriminatorImpl::forward(
    const torch::Tensor& traj_abs, const torch::Tensor& traj_rel,
    const TrajectoryBatch& batch, ContextMapsImpl* maps) {
  const ModelConfig& c = config_;
  TORCH_CHECK(
      traj_abs.dim() == 3 && traj_abs.sizes() == traj_rel.sizes() &&
          traj_abs.size(2) == 2,
      "TrajectoryDiscriminator: traj_abs and traj_rel must both be [T, B, 2]");
  const int64_t t = traj_rel.size(0);
  const int64_t b = traj_rel.size(1);
  torch::Tensor enc_in = embedding_(traj_rel / ScaleView(batch.scale));
  if (c.use_maps) {
    TORCH_CHECK(maps != nullptr,
                "TrajectoryDiscriminator: use_maps needs the ContextMaps");
    // Read-only view: the maps enter detached, D's loss never changes them.
    const torch::Tensor patches = maps->Select(
        batch.scene.repeat({t}), traj_abs.reshape({t * b, 2}), c.patch_size,
        /*detach=*/true, c.patch_stride);
    enc_in = torch::cat(
        {enc_in, map_decoder_(patches).view({t, b, c.map_embedding_dim})}, 2);
  }
  torch::Tensor h = std::get<0>(std::get<1>(encoder_->forward(enc_in)))
                        .select(0, 0);  // [B, H]
  if (c.disc_pooling) {
    h = pool_(h, traj_abs.select(0, 0), batch.scale.to(torch::kFloat),
              batch.seq_start_end);
  }
  return classifier_->forward(h).reshape({b});
}

// ---------------------------------------------------------------------------
torch::Tensor FullRealAbs(const TrajectoryBatch& batch) {
  return torch::cat({batch.obs_abs, batch.pred_abs}, 0);
}
torch::Tensor FullRealRel(const TrajectoryBatch& batch) {
  return torch::cat({batch.obs_rel, batch.pred_rel}, 0);
}
torch::Tensor FullFakeRel(const TrajectoryBatch& batch,
                          const torch::Tensor& pred_rel) {
  return torch::cat({batch.obs_rel, pred_rel}, 0);
}
torch::Tensor FullFakeAbs(const TrajectoryBatch& batch,
                          const torch::Tensor& pred_rel) {
  const int64_t o = batch.obs_abs.size(0);
  return torch::cat(
      {batch.obs_abs,
       RelativeToAbsolute(pred_rel, batch.obs_abs.select(0, o - 1))},
      0);
}

}  // namespace dcm::predictor
