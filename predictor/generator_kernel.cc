#include "predictor/generator_kernel.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "predictor/vector8.h"

namespace dcm::predictor {
namespace {

using vec::kLanes;
using vec::Load;
using vec::Store;
using vec::V8;

#define DCM_GENERATOR_CLONES DCM_KERNEL_CLONES("arch=x86-64-v3", "default")

int64_t RoundUp(int64_t n) { return (n + kLanes - 1) / kLanes * kLanes; }

// Output columns [o0, o0 + 8 V) of rows [r0, r0 + R): y = act(b + x wt).
// Fully unrolled so that the R V accumulators live in registers.
template <int R, int V>
__attribute__((always_inline)) inline void DenseTile(
    const float* wt, const float* bias, int64_t in, int64_t out,
    int64_t out_pad, const float* x, int64_t x_stride, int64_t r0, int64_t o0,
    float* y, int64_t y_stride, bool relu) {
  const float* xr[R];
#pragma GCC unroll 4
  for (int r = 0; r < R; ++r) xr[r] = x + (r0 + r) * x_stride;
  V8 acc[R][V];
#pragma GCC unroll 4
  for (int v = 0; v < V; ++v) {
    const V8 b = Load(bias + o0 + v * kLanes);
#pragma GCC unroll 4
    for (int r = 0; r < R; ++r) acc[r][v] = b;
  }
  for (int64_t k = 0; k < in; ++k) {
    const float* wk = wt + k * out_pad + o0;
    V8 w[V];
#pragma GCC unroll 4
    for (int v = 0; v < V; ++v) w[v] = Load(wk + v * kLanes);
#pragma GCC unroll 4
    for (int r = 0; r < R; ++r) {
      const float xv = xr[r][k];
#pragma GCC unroll 4
      for (int v = 0; v < V; ++v) acc[r][v] += w[v] * xv;
    }
  }
  const V8 zero = {};
#pragma GCC unroll 4
  for (int r = 0; r < R; ++r) {
    float* yr = y + (r0 + r) * y_stride;
#pragma GCC unroll 4
    for (int v = 0; v < V; ++v) {
      V8 a = acc[r][v];
      if (relu) a = a > zero ? a : zero;
      const int64_t c0 = o0 + v * kLanes;
      const int64_t n = std::min<int64_t>(kLanes, out - c0);
      if (n == kLanes) {
        Store(yr + c0, a);
      } else if (n > 0) {
        float tmp[kLanes];
        Store(tmp, a);
        std::memcpy(yr + c0, tmp, sizeof(float) * static_cast<size_t>(n));
      }
    }
  }
}

// y [rows][y_stride] columns [0, out) = act(b + x W^T) for x [rows][x_stride]
// columns [0, in); wt [in][out_pad], bias [out_pad] (out_pad = out rounded up
// to 8, zero padded). Four rows share every weight load; the last rows go
// one at a time, 32 columns per pass.
DCM_GENERATOR_CLONES void DenseRows(const float* wt, const float* bias,
                                    int64_t in, int64_t out, int64_t out_pad,
                                    const float* x, int64_t x_stride,
                                    int64_t rows, float* y, int64_t y_stride,
                                    bool relu) {
  int64_t r0 = 0;
  for (; r0 + 4 <= rows; r0 += 4) {
    int64_t o0 = 0;
    for (; o0 + 2 * kLanes <= out_pad; o0 += 2 * kLanes) {
      DenseTile<4, 2>(wt, bias, in, out, out_pad, x, x_stride, r0, o0, y,
                      y_stride, relu);
    }
    if (o0 < out_pad) {
      DenseTile<4, 1>(wt, bias, in, out, out_pad, x, x_stride, r0, o0, y,
                      y_stride, relu);
    }
  }
  for (; r0 < rows; ++r0) {
    int64_t o0 = 0;
    for (; o0 + 4 * kLanes <= out_pad; o0 += 4 * kLanes) {
      DenseTile<1, 4>(wt, bias, in, out, out_pad, x, x_stride, r0, o0, y,
                      y_stride, relu);
    }
    for (; o0 < out_pad; o0 += kLanes) {
      DenseTile<1, 1>(wt, bias, in, out, out_pad, x, x_stride, r0, o0, y,
                      y_stride, relu);
    }
  }
}

// pre [n][m_pad] = relu(g0 * rel_x + g1 * rel_y + hc_j) for the n pairs
// (i, j) of agent i: PoolHiddenNet's first layer, decomposed (sgan.h). The
// loops sit in an always-inline helper: clang checks the vector ABI of calls
// made directly in a target_clones function against its default target.
__attribute__((always_inline)) inline void PoolPreBody(const float* g,
                                                       int64_t m_pad,
                                                       const float* hc,
                                                       const float* rel_xy,
                                                       int64_t n, float* pre) {
  const V8 zero = {};
  for (int64_t j = 0; j < n; ++j) {
    const float rx = rel_xy[2 * j], ry = rel_xy[2 * j + 1];
    const float* hj = hc + j * m_pad;
    float* pj = pre + j * m_pad;
    for (int64_t m = 0; m < m_pad; m += kLanes) {
      V8 a = Load(hj + m) + Load(g + m) * rx + Load(g + m_pad + m) * ry;
      Store(pj + m, a > zero ? a : zero);
    }
  }
}

DCM_GENERATOR_CLONES void PoolPre(const float* g, int64_t m_pad,
                                  const float* hc, const float* rel_xy,
                                  int64_t n, float* pre) {
  PoolPreBody(g, m_pad, hc, rel_xy, n, pre);
}

float* Sized(std::vector<float>& v, int64_t n) {
  if (static_cast<int64_t>(v.size()) < n) v.resize(static_cast<size_t>(n));
  return v.data();
}

// PatchSelection's corner along one axis (context_maps.cc PatchCorners):
// round half up in double, non-finite and absurd centres clamped first.
int64_t Corner(float centre, int64_t half_span) {
  double c = static_cast<double>(centre);
  if (std::isnan(c)) c = 0.0;
  c = std::clamp(c, -1e7, 1e7);
  return static_cast<int64_t>(std::floor(c + 0.5)) - half_span;
}

// One patch [F][size][size] of `map` with corner (x0, y0): map pixels
// (x0 + j stride, y0 + i stride), zero outside the map (CropPatches).
void CropPatch(const MapView& map, int64_t features, int64_t size,
               int64_t stride, int64_t x0, int64_t y0, float* dst) {
  const int64_t h = map.height, w = map.width;
  for (int64_t ch = 0; ch < features; ++ch) {
    for (int64_t i = 0; i < size; ++i) {
      float* row = dst + (ch * size + i) * size;
      const int64_t y = y0 + i * stride;
      if (y < 0 || y >= h) {
        std::fill(row, row + size, 0.0f);
        continue;
      }
      const float* src = map.data + (ch * h + y) * w;
      for (int64_t j = 0; j < size; ++j) {
        const int64_t x = x0 + j * stride;
        row[j] = x >= 0 && x < w ? src[x] : 0.0f;
      }
    }
  }
}

}  // namespace

int64_t PixelPad(int64_t pixels) { return RoundUp(pixels); }

// AVX2 without FMA: products are rounded before they are summed. Training's
// no-gradient pass (the discriminator step's fakes) runs this too, and GAN
// training amplifies rounding differences: with fused multiply-adds here,
// DistributedTrainTest's 2 ranks ended 0.0098 from one process after 20
// steps instead of within its 1e-4.
#define DCM_PIXELWISE_CLONES DCM_KERNEL_CLONES("avx2", "default")
DCM_PIXELWISE_CLONES void PixelwiseMlp(const float* x, int64_t n, int64_t f,
                                       int64_t pixels,
                                       const std::vector<LinearWeights>& layers,
                                       float* y) {
  V8 a[kMaxPixelChannels];
  V8 b[kMaxPixelChannels];
  const V8 zero = {};
  const int64_t pad = RoundUp(pixels);
  const int64_t c_out = layers.back().out;
  for (int64_t i = 0; i < n; ++i) {
    const float* xi = x + i * f * pixels;
    float* yi = y + i * c_out * pad;
    for (int64_t p0 = 0; p0 < pad; p0 += kLanes) {
      const int64_t lanes = std::min<int64_t>(kLanes, pixels - p0);
      for (int64_t c = 0; c < f; ++c) {
        a[c] = zero;
        if (lanes > 0)
          std::memcpy(&a[c], xi + c * pixels + p0, sizeof(float) * lanes);
      }
      V8* cur = a;
      V8* nxt = b;
      for (const LinearWeights& l : layers) {
        for (int64_t o = 0; o < l.out; ++o) {
          const float* w = l.weight.data() + o * l.in;
          V8 acc = cur[0] * w[0];
          for (int64_t c = 1; c < l.in; ++c) acc += cur[c] * w[c];
          if (!l.bias.empty()) acc += l.bias[o];
          nxt[o] = acc > zero ? acc : zero;
        }
        std::swap(cur, nxt);
      }
      for (int64_t o = 0; o < c_out; ++o)
        std::memcpy(yi + o * pad + p0, &cur[o], sizeof(V8));
    }
  }
}

GeneratorKernel::Dense GeneratorKernel::MakeDense(const LinearWeights& l) {
  Dense d;
  d.in = l.in;
  d.out = l.out;
  d.out_pad = RoundUp(l.out);
  d.wt.assign(static_cast<size_t>(d.in * d.out_pad), 0.0f);
  d.bias.assign(static_cast<size_t>(d.out_pad), 0.0f);
  for (int64_t o = 0; o < l.out; ++o) {
    for (int64_t k = 0; k < l.in; ++k)
      d.wt[k * d.out_pad + o] = l.weight[o * l.in + k];
    if (!l.bias.empty()) d.bias[o] = l.bias[o];
  }
  return d;
}

GeneratorKernel::GeneratorKernel(GeneratorKernelWeights weights)
    : w_(std::move(weights)) {
  enc_embedding_ = MakeDense(w_.enc_embedding);
  if (w_.use_maps) {
    // map_out reads [pixel][channel]; PixelwiseMlp writes [channel][pad]:
    // permute its input index once, pad columns get weight 0 (exact).
    const int64_t pixels = w_.patch_size * w_.patch_size;
    const int64_t pad = RoundUp(pixels);
    const int64_t c_out = w_.map_pixel_layers.back().out;
    LinearWeights permuted;
    permuted.in = c_out * pad;
    permuted.out = w_.map_out.out;
    permuted.bias = w_.map_out.bias;
    permuted.weight.assign(static_cast<size_t>(permuted.in * permuted.out),
                           0.0f);
    for (int64_t o = 0; o < permuted.out; ++o)
      for (int64_t px = 0; px < pixels; ++px)
        for (int64_t c = 0; c < c_out; ++c)
          permuted.weight[o * permuted.in + c * pad + px] =
              w_.map_out.weight[o * w_.map_out.in + px * c_out + c];
    map_out_ = MakeDense(permuted);
  }
  if (w_.use_pooling) {
    // W1 = [W_e | W_h] over [E + H]; the embedding A rel + a. G = W_e A,
    // HC_j = W_h h_j + (W_e a + b1).
    const LinearWeights& first = w_.pool_first;
    const LinearWeights& emb = w_.pool_embedding;
    const int64_t m = first.out, e = emb.out, h = first.in - e;
    LinearWeights hidden;
    hidden.in = h;
    hidden.out = m;
    hidden.weight.resize(static_cast<size_t>(m * h));
    hidden.bias.resize(static_cast<size_t>(m));
    const int64_t m_pad = RoundUp(m);
    pool_g_.assign(static_cast<size_t>(2 * m_pad), 0.0f);
    for (int64_t o = 0; o < m; ++o) {
      const float* w1 = first.weight.data() + o * first.in;
      double c = first.bias.empty() ? 0.0 : first.bias[o];
      double g0 = 0.0, g1 = 0.0;
      for (int64_t k = 0; k < e; ++k) {
        if (!emb.bias.empty()) c += static_cast<double>(w1[k]) * emb.bias[k];
        g0 += static_cast<double>(w1[k]) * emb.weight[2 * k];
        g1 += static_cast<double>(w1[k]) * emb.weight[2 * k + 1];
      }
      pool_g_[o] = static_cast<float>(g0);
      pool_g_[m_pad + o] = static_cast<float>(g1);
      hidden.bias[o] = static_cast<float>(c);
      for (int64_t k = 0; k < h; ++k) hidden.weight[o * h + k] = w1[e + k];
    }
    pool_hidden_ = MakeDense(hidden);
    pool_second_ = MakeDense(w_.pool_second);
  }
  for (const LinearWeights& l : w_.context_mlp)
    context_mlp_.push_back(MakeDense(l));
  // The layers above live on as their transposed copies only.
  w_.enc_embedding = {};
  w_.map_out = {};
  w_.pool_embedding = {};
  w_.pool_first = {};
  w_.pool_second = {};
  w_.context_mlp.clear();
}

// Buffers of one thread's calls: they grow to the largest call and are kept,
// so a steady stream of predictions allocates nothing.
struct GeneratorKernel::Scratch {
  std::vector<float> rel;            // [O B][2] obs_rel / scale
  std::vector<float> enc_x;          // [O B][E (+ E_m)] encoder inputs
  std::vector<float> patches, feat;  // a chunk of map patches, features
  std::vector<float> state, cell;    // encoder: [B][in + H], [B][H]
  std::vector<float> hc, pre, pair_rel, pair_feat;  // pooling
  std::vector<float> ctx_in, ctx_a, ctx_b;          // context MLP
  std::vector<float> dec_state, dec_cell;           // decoder
  std::vector<int64_t> window_of;                   // [B]
};

void GeneratorKernel::Forward(const GeneratorKernelInput& in,
                              float* pred_rel) const {
  thread_local Scratch s;
  EncoderInputs(in, s);
  Encode(in, s);
  const float* ctx = Context(in, s);
  Decode(in, s, ctx, pred_rel);
}

void GeneratorKernel::EncoderInputs(const GeneratorKernelInput& in,
                                    Scratch& s) const {
  const int64_t o = w_.obs_len, b = in.agents;
  const int64_t e = enc_embedding_.out;
  const int64_t enc_in = w_.encoder->in();
  float* rel = Sized(s.rel, o * b * 2);
  for (int64_t n = 0; n < o * b; ++n)
    for (int d = 0; d < 2; ++d)
      rel[2 * n + d] = in.obs_rel[2 * n + d] / in.scale[n % b];
  float* enc_x = Sized(s.enc_x, o * b * enc_in);
  DenseRows(enc_embedding_.wt.data(), enc_embedding_.bias.data(), 2, e,
            enc_embedding_.out_pad, rel, 2, o * b, enc_x, enc_in, false);
  if (!w_.use_maps) return;
  // MapDecoder_P of the patch at every observed position, in chunks whose
  // patches and features stay in cache.
  const int64_t f = w_.map_features, p = w_.patch_size;
  const int64_t pixels = p * p, pad = RoundUp(pixels);
  const int64_t c_out = w_.map_pixel_layers.back().out;
  const int64_t half = (p / 2) * w_.patch_stride;
  constexpr int64_t kChunk = 64;
  const int64_t rows = o * b;
  float* patches = Sized(s.patches, std::min(rows, kChunk) * f * pixels);
  float* feat = Sized(s.feat, std::min(rows, kChunk) * c_out * pad);
  for (int64_t n0 = 0; n0 < rows; n0 += kChunk) {
    const int64_t m = std::min(kChunk, rows - n0);
    for (int64_t i = 0; i < m; ++i) {
      const int64_t n = n0 + i;  // = t B + agent
      const float* c = in.map_centres + 2 * n;
      CropPatch(in.maps[in.scene[n % b]], f, p, w_.patch_stride,
                Corner(c[0], half), Corner(c[1], half),
                patches + i * f * pixels);
    }
    PixelwiseMlp(patches, m, f, pixels, w_.map_pixel_layers, feat);
    DenseRows(map_out_.wt.data(), map_out_.bias.data(), map_out_.in,
              map_out_.out, map_out_.out_pad, feat, c_out * pad, m,
              enc_x + n0 * enc_in + e, enc_in, false);
  }
}

void GeneratorKernel::Encode(const GeneratorKernelInput& in, Scratch& s) const {
  const int64_t o = w_.obs_len, b = in.agents;
  const LstmKernel& encoder = *w_.encoder;
  const int64_t enc_in = encoder.in();
  const int64_t width = enc_in + encoder.hidden();
  float* state = Sized(s.state, b * width);
  float* cell = Sized(s.cell, b * encoder.hidden());
  std::fill(state, state + b * width, 0.0f);
  std::fill(cell, cell + b * encoder.hidden(), 0.0f);
  for (int64_t t = 0; t < o; ++t) {
    for (int64_t a = 0; a < b; ++a)
      std::memcpy(state + a * width, s.enc_x.data() + (t * b + a) * enc_in,
                  sizeof(float) * static_cast<size_t>(enc_in));
    encoder.Step(state, width, b, cell);
  }
}

const float* GeneratorKernel::Context(const GeneratorKernelInput& in,
                                      Scratch& s) const {
  const int64_t o = w_.obs_len, b = in.agents;
  const int64_t enc_in = w_.encoder->in();
  const int64_t hidden = w_.encoder->hidden();
  const int64_t width = enc_in + hidden;
  const float* h_enc = s.state.data() + enc_in;  // row stride `width`
  const int64_t pool_out = w_.use_pooling ? pool_second_.out : 0;
  const int64_t ctx_w = hidden + pool_out;
  float* ctx_in = Sized(s.ctx_in, b * ctx_w);
  for (int64_t a = 0; a < b; ++a)
    std::memcpy(ctx_in + a * ctx_w, h_enc + a * width,
                sizeof(float) * static_cast<size_t>(hidden));
  if (w_.use_pooling) {
    // pool_i = max_j relu(W2 relu(G rel_ij + HC_j) + b2) over the window.
    const int64_t m_pad = pool_hidden_.out_pad;
    float* hc = Sized(s.hc, b * m_pad);
    DenseRows(pool_hidden_.wt.data(), pool_hidden_.bias.data(), hidden,
              pool_hidden_.out, m_pad, h_enc, width, b, hc, m_pad, false);
    const float* last = in.obs_abs + (o - 1) * b * 2;
    for (int64_t win = 0; win < in.windows; ++win) {
      const int64_t start = in.seq_start_end[2 * win];
      const int64_t n = in.seq_start_end[2 * win + 1] - start;
      float* pre = Sized(s.pre, n * m_pad);
      float* pair_rel = Sized(s.pair_rel, n * 2);
      float* pair_feat = Sized(s.pair_feat, n * pool_out);
      for (int64_t i = start; i < start + n; ++i) {
        for (int64_t j = 0; j < n; ++j)
          for (int d = 0; d < 2; ++d)
            pair_rel[2 * j + d] =
                (last[2 * (start + j) + d] - last[2 * i + d]) / in.scale[i];
        PoolPre(pool_g_.data(), m_pad, hc + start * m_pad, pair_rel, n, pre);
        DenseRows(pool_second_.wt.data(), pool_second_.bias.data(),
                  pool_second_.in, pool_out, pool_second_.out_pad, pre, m_pad,
                  n, pair_feat, pool_out, true);
        // ReLU features: the max over the pairs starts from 0.
        float* dst = ctx_in + i * ctx_w + hidden;
        std::fill(dst, dst + pool_out, 0.0f);
        for (int64_t j = 0; j < n; ++j)
          for (int64_t q = 0; q < pool_out; ++q)
            dst[q] = std::max(dst[q], pair_feat[j * pool_out + q]);
      }
    }
  }
  const float* ctx = ctx_in;
  int64_t cols = ctx_w;
  for (size_t l = 0; l < context_mlp_.size(); ++l) {
    const Dense& d = context_mlp_[l];
    float* y = Sized(l % 2 == 0 ? s.ctx_a : s.ctx_b, b * d.out);
    DenseRows(d.wt.data(), d.bias.data(), d.in, d.out, d.out_pad, ctx, cols, b,
              y, d.out, true);
    ctx = y;
    cols = d.out;
  }
  return ctx;  // [B][H_dec - noise_dim]
}

void GeneratorKernel::Decode(const GeneratorKernelInput& in, Scratch& s,
                             const float* ctx, float* pred_rel) const {
  // K B rows (row k B + a), state [2 + H_dec]: the last displacement
  // (normalised), then h0 = [ctx, z]; c0 = 0.
  const int64_t o = w_.obs_len, b = in.agents, k = in.samples;
  const LstmKernel& decoder = *w_.decoder;
  const int64_t dec_h = decoder.hidden();
  const int64_t z = w_.noise_dim;
  const int64_t ctx_cols = dec_h - z;
  const int64_t rows = k * b;
  const int64_t width = 2 + dec_h;
  float* state = Sized(s.dec_state, rows * width);
  float* cell = Sized(s.dec_cell, rows * dec_h);
  std::fill(cell, cell + rows * dec_h, 0.0f);
  if (static_cast<int64_t>(s.window_of.size()) < b)
    s.window_of.resize(static_cast<size_t>(b));
  int64_t* window_of = s.window_of.data();
  for (int64_t win = 0; win < in.windows; ++win)
    for (int64_t a = in.seq_start_end[2 * win];
         a < in.seq_start_end[2 * win + 1]; ++a)
      window_of[a] = win;
  const int64_t noise_rows = w_.noise_global ? in.windows : b;
  const float* rel_last = s.rel.data() + (o - 1) * b * 2;
  for (int64_t i = 0; i < k; ++i) {
    for (int64_t a = 0; a < b; ++a) {
      float* row = state + (i * b + a) * width;
      row[0] = rel_last[2 * a];
      row[1] = rel_last[2 * a + 1];
      std::memcpy(row + 2, ctx + a * ctx_cols,
                  sizeof(float) * static_cast<size_t>(ctx_cols));
      if (z > 0) {
        const int64_t nr = w_.noise_global ? window_of[a] : a;
        std::memcpy(row + 2 + ctx_cols, in.noise + (i * noise_rows + nr) * z,
                    sizeof(float) * static_cast<size_t>(z));
      }
    }
  }
  // Each step: the cell, then step = [step +] hidden2pos(h) written back as
  // the next input; the output in pixels.
  const float* wp = w_.hidden2pos.weight.data();
  const float bp0 = w_.hidden2pos.bias.empty() ? 0.0f : w_.hidden2pos.bias[0];
  const float bp1 = w_.hidden2pos.bias.empty() ? 0.0f : w_.hidden2pos.bias[1];
  const int64_t pred = w_.pred_len;
  for (int64_t t = 0; t < pred; ++t) {
    decoder.Step(state, width, rows, cell);
    for (int64_t r = 0; r < rows; ++r) {
      float* row = state + r * width;
      const float* hr = row + 2;
      float v0 = 0.0f, v1 = 0.0f;
      for (int64_t j = 0; j < dec_h; ++j) {
        v0 += wp[j] * hr[j];
        v1 += wp[dec_h + j] * hr[j];
      }
      v0 += bp0;
      v1 += bp1;
      row[0] = w_.residual_decoder ? row[0] + v0 : v0;
      row[1] = w_.residual_decoder ? row[1] + v1 : v1;
      const int64_t i = r / b, a = r % b;
      float* out = pred_rel + ((i * pred + t) * b + a) * 2;
      out[0] = row[0] * in.scale[a];
      out[1] = row[1] * in.scale[a];
    }
  }
}

}  // namespace dcm::predictor
