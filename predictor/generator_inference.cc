// The generator's inference kernels: building LstmKernel and
// GeneratorKernel from the parameters (once per weights) and the passes that
// run them under c10::InferenceMode (sgan.h, TrajectoryGeneratorImpl).
#include <cstring>
#include <optional>
#include <tuple>
#include <utility>

#include "predictor/generator_kernel.h"
#include "predictor/lstm_kernel.h"
#include "predictor/sgan.h"
#include "predictor/sgan_internal.h"

namespace dcm::predictor {
namespace {

namespace nn = torch::nn;

const float* FloatsOrNull(const torch::Tensor& t) {
  return t.defined() ? t.data_ptr<float>() : nullptr;
}

// The kernel for an LSTM layer's weights (LibTorch layouts), or nullopt
// outside inference or when the kernel does not take the layer (size,
// dtype).
std::optional<LstmKernel> InferenceKernel(const torch::Tensor& w_ih,
                                          const torch::Tensor& w_hh,
                                          const torch::Tensor& b_ih,
                                          const torch::Tensor& b_hh) {
  if (!UseInferenceKernels() || !w_ih.defined() || !w_hh.defined() ||
      w_ih.scalar_type() != torch::kFloat || !w_ih.device().is_cpu() ||
      !LstmKernel::Supports(w_hh.size(1))) {
    return std::nullopt;
  }
  const torch::Tensor wi = w_ih.contiguous();
  const torch::Tensor wh = w_hh.contiguous();
  const torch::Tensor bi = b_ih.defined() ? b_ih.contiguous() : b_ih;
  const torch::Tensor bh = b_hh.defined() ? b_hh.contiguous() : b_hh;
  return LstmKernel(wi.data_ptr<float>(), wh.data_ptr<float>(),
                    FloatsOrNull(bi), FloatsOrNull(bh), wi.size(1), wh.size(1));
}

// w_ih, w_hh, b_ih, b_hh of a one-layer, one-direction nn::LSTM without
// projections; empty for any other LSTM.
std::vector<torch::Tensor> LayerWeights(const nn::LSTM& lstm) {
  const nn::LSTMOptions& o = lstm->options;
  if (o.num_layers() != 1 || o.bidirectional() || o.proj_size() != 0 ||
      o.batch_first()) {
    return {};
  }
  const auto params = lstm->named_parameters(/*recurse=*/false);
  std::vector<torch::Tensor> weights;
  for (const char* name :
       {"weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0"}) {
    const torch::Tensor* t = params.find(name);
    weights.push_back(t != nullptr ? *t : torch::Tensor());
  }
  return weights;
}

}  // namespace

namespace internal {

// A Linear's parameters as plain floats (LibTorch's layout).
LinearWeights CopyLinear(const nn::LinearImpl& linear) {
  LinearWeights l;
  const torch::Tensor w = linear.weight.to(torch::kFloat).contiguous();
  l.out = w.size(0);
  l.in = w.size(1);
  l.weight.assign(w.data_ptr<float>(), w.data_ptr<float>() + w.numel());
  if (linear.bias.defined()) {
    const torch::Tensor b = linear.bias.to(torch::kFloat).contiguous();
    l.bias.assign(b.data_ptr<float>(), b.data_ptr<float>() + b.numel());
  }
  return l;
}

// Whether the generator runs its LSTMs through LstmKernel: under
// c10::InferenceMode (serving, evaluation, validation), not under a plain
// NoGradGuard. Training's no-gradient pass (the fakes of the discriminator
// step) keeps LibTorch's modules: a GAN's training amplifies float-level
// differences, and with the kernel there a 2-rank run ended 0.016 from the
// one-process run after 20 steps instead of 3e-5
// (DistributedTrainTest.TwoRanksMatchOneProcessWithinTheTolerance; one
// process with and without the kernel differs as much: training is that
// sensitive, not the kernel wrong).
bool UseInferenceKernels() { return c10::InferenceMode::is_enabled(); }

// Final hidden state [B, H] of the kernel's LSTM over x [T, B, I] (float)
// from the zero state: what nn::LSTM's h_n gives for one layer.
torch::Tensor LastHidden(const LstmKernel& kernel, const torch::Tensor& x) {
  const int64_t in = kernel.in();
  TORCH_CHECK(x.dim() == 3 && x.size(2) == in, "LSTM input has ", x.size(-1),
              " features, the layer ", in);
  const int64_t rows = x.size(1);
  torch::Tensor xh = torch::zeros({rows, in + kernel.hidden()}, torch::kFloat);
  torch::Tensor c = torch::zeros({rows, kernel.hidden()}, torch::kFloat);
  const torch::Tensor xc = x.to(torch::kFloat).contiguous();
  const float* px = xc.data_ptr<float>();
  float* pxh = xh.data_ptr<float>();
  for (int64_t t = 0; t < x.size(0); ++t) {
    for (int64_t r = 0; r < rows; ++r) {
      std::memcpy(pxh + r * xh.size(1), px + (t * rows + r) * in,
                  sizeof(float) * static_cast<size_t>(in));
    }
    kernel.Step(pxh, xh.size(1), rows, c.data_ptr<float>());
  }
  return xh.narrow(1, in, kernel.hidden()).contiguous();
}

}  // namespace internal

using internal::CopyLinear;
using internal::UseInferenceKernels;

std::shared_ptr<const TrajectoryGeneratorImpl::InferenceKernels>
TrajectoryGeneratorImpl::Kernels() {
  // A parameter changed when its tensor, its storage or its version counter
  // (bumped by every in-place write: loading, an optimiser step) did.
  const auto key_of = [](const torch::Tensor& t) {
    return t.defined()
               ? std::make_tuple(
                     static_cast<const void*>(t.unsafeGetTensorImpl()),
                     static_cast<const void*>(t.data_ptr()), t._version())
               : std::make_tuple(static_cast<const void*>(nullptr),
                                 static_cast<const void*>(nullptr), int64_t{0});
  };
  std::lock_guard<std::mutex> lock(kernels_mu_);
  if (kernels_ != nullptr && kernels_->key.size() == kernel_params_.size()) {
    bool same = true;
    for (size_t i = 0; i < kernel_params_.size() && same; ++i)
      same = kernels_->key[i] == key_of(kernel_params_[i]);
    if (same) return kernels_;
  }
  std::vector<std::tuple<const void*, const void*, int64_t>> key;
  for (const torch::Tensor& t : kernel_params_) key.push_back(key_of(t));
  auto built = std::make_shared<InferenceKernels>();
  built->key = std::move(key);
  const std::vector<torch::Tensor> enc = LayerWeights(encoder_);
  if (!enc.empty())
    built->encoder = InferenceKernel(enc[0], enc[1], enc[2], enc[3]);
  // Without map reads the decoder's input is dec_embedding(step), so its
  // input weights fold into one [4 H, 2] layer: W_ih (W_e s + b_e) + b_ih.
  if (config_.use_maps && config_.decoder_map_read) {
    kernels_ = std::move(built);
    return kernels_;
  }
  const torch::Tensor w_ih = decoder_->weight_ih;
  const torch::Tensor b_e = dec_embedding_->bias.defined()
                                ? dec_embedding_->bias
                                : torch::zeros({w_ih.size(1)});
  torch::Tensor b_ih = torch::mv(w_ih, b_e);
  if (decoder_->bias_ih.defined()) b_ih = b_ih + decoder_->bias_ih;
  built->whole = BuildWholeKernel(
      built->encoder,
      InferenceKernel(torch::mm(w_ih, dec_embedding_->weight),
                      decoder_->weight_hh, b_ih, decoder_->bias_hh));
  kernels_ = std::move(built);
  return kernels_;
}

bool TrajectoryGeneratorImpl::RunsWholeKernel() {
  c10::InferenceMode guard;
  return Kernels()->whole.has_value();
}

std::optional<GeneratorKernel> TrajectoryGeneratorImpl::BuildWholeKernel(
    const std::optional<LstmKernel>& encoder,
    const std::optional<LstmKernel>& decoder) const {
  const ModelConfig& c = config_;
  if (!encoder || !decoder ||
      (c.use_maps && !map_decoder_->fused_pixelwise())) {
    return std::nullopt;
  }
  GeneratorKernelWeights w;
  w.obs_len = c.obs_len;
  w.pred_len = c.pred_len;
  w.enc_embedding = CopyLinear(*enc_embedding_);
  w.use_maps = c.use_maps;
  if (c.use_maps) {
    w.map_features = c.map_features;
    w.patch_size = c.patch_size;
    w.patch_stride = c.patch_stride;
    w.map_pixel_layers = map_decoder_->PixelLayers();
    w.map_out = map_decoder_->OutLayer();
  }
  w.encoder = encoder;
  w.use_pooling = c.use_pooling;
  if (c.use_pooling) {
    w.pool_embedding = pool_->EmbeddingLayer();
    w.pool_first = pool_->FirstLayer();
    w.pool_second = pool_->SecondLayer();
  }
  for (const auto& m : context_mlp_->modules(/*include_self=*/false)) {
    if (auto* linear = m->as<nn::Linear>())
      w.context_mlp.push_back(CopyLinear(*linear));
  }
  w.noise_dim = c.noise_dim;
  w.noise_global = c.noise_mix == NoiseMix::kGlobal;
  w.decoder = decoder;
  w.hidden2pos = CopyLinear(*hidden2pos_);
  w.residual_decoder = c.residual_decoder;
  return GeneratorKernel(std::move(w));
}

std::optional<torch::Tensor> TrajectoryGeneratorImpl::ForwardWhole(
    const GeneratorKernel& kernel, const TrajectoryBatch& batch,
    ContextMapsImpl* maps, int64_t k, const torch::Tensor& noise) {
  const ModelConfig& c = config_;
  const int64_t b = batch.obs_rel.size(1);
  const auto floats = [](const torch::Tensor& t) {
    return t.to(torch::kFloat).contiguous();
  };
  const auto longs = [](const torch::Tensor& t) {
    return t.to(torch::kLong).contiguous();
  };
  const torch::Tensor obs_rel = floats(batch.obs_rel);
  const torch::Tensor obs_abs = floats(batch.obs_abs);
  const torch::Tensor scale = floats(batch.scale);
  const torch::Tensor sse = longs(batch.seq_start_end);
  TORCH_CHECK(obs_rel.dim() == 3 && obs_rel.size(2) == 2 &&
                  obs_abs.sizes() == obs_rel.sizes() && scale.dim() == 1 &&
                  scale.size(0) == b && sse.dim() == 2 && sse.size(1) == 2,
              "TrajectoryGenerator: batch tensors do not match B = ", b);
  const int64_t* bounds = sse.data_ptr<int64_t>();
  int64_t expect = 0;
  for (int64_t w = 0; w < sse.size(0); ++w) {
    TORCH_CHECK(bounds[2 * w] == expect && bounds[2 * w + 1] > expect,
                "TrajectoryGenerator: seq_start_end must be contiguous, "
                "non-empty windows from 0");
    expect = bounds[2 * w + 1];
  }
  TORCH_CHECK(expect == b, "TrajectoryGenerator: seq_start_end covers ", expect,
              " agents, B = ", b);
  GeneratorKernelInput in;
  in.agents = b;
  in.windows = sse.size(0);
  in.samples = k;
  in.obs_rel = obs_rel.data_ptr<float>();
  in.obs_abs = obs_abs.data_ptr<float>();
  in.scale = scale.data_ptr<float>();
  in.seq_start_end = bounds;
  torch::Tensor centres, scene;
  std::vector<torch::Tensor> map_data;
  std::vector<MapView> views;
  if (c.use_maps) {
    TORCH_CHECK(maps != nullptr,
                "TrajectoryGenerator: use_maps needs the ContextMaps");
    for (int64_t i = 0; i < maps->num_scenes(); ++i) {
      const torch::Tensor& m = maps->map(i);
      if (m.dim() != 3 || m.size(0) != c.map_features ||
          m.scalar_type() != torch::kFloat || !m.device().is_cpu()) {
        return std::nullopt;
      }
      map_data.push_back(m.contiguous());
      views.push_back(
          {map_data.back().data_ptr<float>(), m.size(1), m.size(2)});
    }
    centres = batch.patch_offset.defined()
                  ? floats(batch.obs_abs + batch.patch_offset)
                  : obs_abs;
    TORCH_CHECK(centres.sizes() == obs_abs.sizes(),
                "TrajectoryGenerator: patch_offset must be [O, B, 2]");
    scene = longs(batch.scene);
    TORCH_CHECK(scene.dim() == 1 && scene.size(0) == b,
                "TrajectoryGenerator: scene must be [B]");
    const int64_t* sc = scene.data_ptr<int64_t>();
    for (int64_t a = 0; a < b; ++a) {
      TORCH_CHECK(sc[a] >= 0 && sc[a] < maps->num_scenes(),
                  "ContextMaps::Select: scene index ", sc[a],
                  " out of range [0, ", maps->num_scenes(), ")");
    }
    in.map_centres = centres.data_ptr<float>();
    in.maps = views.data();
    in.scene = sc;
  }
  torch::Tensor z;
  if (c.noise_dim > 0) {
    z = floats(noise);
    in.noise = z.data_ptr<float>();
  }
  torch::Tensor out = torch::empty({k, c.pred_len, b, 2}, torch::kFloat);
  kernel.Forward(in, out.data_ptr<float>());
  return out;
}

}  // namespace dcm::predictor
