// Unit tests of the LibTorch model pieces: PatchSelection, the map decoders
// and encoder, the auxiliary losses, pooling, generator, discriminator and
// the loss functions.
#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "gtest/gtest.h"
#include "predictor/context_maps.h"
#include "predictor/losses.h"
#include "predictor/map_auxiliary.h"
#include "predictor/model_config.h"
#include "predictor/model_test_util.h"
#include "predictor/sgan.h"

namespace dcm::predictor {
namespace {

using testing::MakeBatch;
using testing::PatchMask;
using testing::RandomizeOutputLayer;
using testing::SmallConfig;

// A paper row's config (MapEncoder_R width 8) with two 60 x 80 maps.
struct RowSetup {
  explicit RowSetup(const char* row) : config(*ModelConfigForRow(row)) {
    config.resnet_base_width = 8;
    maps = ContextMaps(ContextMapsOptions{.features = config.map_features});
    maps->AddScene(60, 80);
    maps->AddScene(60, 80);
  }
  // The maps the generator reads: null for the rows without maps.
  ContextMapsImpl* used_maps() { return config.use_maps ? maps.get() : nullptr; }
  ModelConfig config;
  ContextMaps maps{nullptr};
};

// Two 60 x 80 maps with the config's features, N(0, 0.1^2).
ContextMaps TwoMaps(const ModelConfig& c) {
  ContextMaps maps(
      ContextMapsOptions{.features = c.map_features, .init_std = 0.1});
  maps->AddScene(60, 80);
  maps->AddScene(60, 80);
  return maps;
}

const auto* const kEnv =
    ::testing::AddGlobalTestEnvironment(new testing::TorchThreadsEnvironment);

// Naive crop: one patch at a time, pixel by pixel, zero outside; sample
// (r, q) reads pixel (centre + (r - p/2) * stride, centre + (q - p/2) * stride).
torch::Tensor NaivePatch(const torch::Tensor& map, double x, double y,
                         int64_t p, int64_t stride = 1) {
  const int64_t c = map.size(0), h = map.size(1), w = map.size(2);
  const int64_t cx = static_cast<int64_t>(std::floor(x + 0.5));
  const int64_t cy = static_cast<int64_t>(std::floor(y + 0.5));
  torch::Tensor out = torch::zeros({c, p, p});
  for (int64_t r = 0; r < p; ++r) {
    for (int64_t q = 0; q < p; ++q) {
      const int64_t row = cy + (r - p / 2) * stride;
      const int64_t col = cx + (q - p / 2) * stride;
      if (row >= 0 && row < h && col >= 0 && col < w) {
        for (int64_t k = 0; k < c; ++k) out[k][r][q] = map[k][row][col];
      }
    }
  }
  return out;
}

// The points as an [N, 2] float tensor (x, y).
torch::Tensor Centres(const std::vector<std::pair<float, float>>& pts) {
  std::vector<float> flat;
  for (auto [x, y] : pts) {
    flat.push_back(x);
    flat.push_back(y);
  }
  return torch::tensor(flat).view({-1, 2});
}

TEST(PatchSelectionTest, EqualsNaiveCropIncludingBordersAndCorners) {
  torch::manual_seed(3);
  const torch::Tensor map = torch::randn({3, 13, 17});
  const float w = 16, h = 12;
  // Corners, the four borders, the centre, outside the image, .5 rounding.
  const std::vector<std::pair<float, float>> pts = {
      {0, 0},     {w, 0},     {0, h},       {w, h},       {8, 0},
      {8, h},     {0, 6},     {w, 6},       {8.4f, 6.6f}, {-3, -2},
      {w + 4, 5}, {7, h + 9}, {2.5f, 3.5f}, {-30, 50},    {1.49f, 10.51f}};
  const torch::Tensor centres = Centres(pts);
  for (int64_t p : {10, 5, 1}) {
    const torch::Tensor got = PatchSelection(map, centres, p);
    ASSERT_EQ(got.sizes(), (std::vector<int64_t>{
                               static_cast<int64_t>(pts.size()), 3, p, p}));
    for (size_t n = 0; n < pts.size(); ++n) {
      EXPECT_TRUE(
          torch::equal(got[n], NaivePatch(map, pts[n].first, pts[n].second, p)))
          << "p=" << p << " point " << n;
    }
  }
  // Centre convention: for p = 10 the centre pixel sits at index 5.
  const torch::Tensor one =
      PatchSelection(map, torch::tensor({{8.f, 6.f}}), 10);
  EXPECT_TRUE(torch::equal(one[0].select(1, 5).select(1, 5),
                           map.select(1, 6).select(1, 8)));
}

// The dilated read (ModelConfig::patch_stride): the same p x p samples
// spread over (p - 1) * stride + 1 pixels, against the naive loop, for the
// gather (autograd) and the copy (no-grad) paths alike, borders included.
TEST(PatchSelectionTest, StridedReadEqualsNaiveStridedCropOnBothPaths) {
  torch::manual_seed(4);
  const torch::Tensor map = torch::randn({2, 41, 53});
  const float w = 52, h = 40;
  const std::vector<std::pair<float, float>> pts = {
      {0, 0},     {w, 0},      {0, h},     {w, h},        {26, 0},
      {26, h},    {0, 20},     {w, 20},    {26.4f, 19.6f}, {-7, -5},
      {w + 9, 5}, {7, h + 14}, {-31, 12},  {w + 30, 20},   {1.49f, 38.51f}};
  const torch::Tensor centres = Centres(pts);
  const torch::Tensor grad_map = map.clone().requires_grad_(true);
  for (int64_t stride : {1, 2, 3, 4}) {
    for (int64_t p : {10, 5, 1}) {
      const torch::Tensor copied = PatchSelection(map, centres, p, stride);
      const torch::Tensor gathered =
          PatchSelection(grad_map, centres, p, stride);
      ASSERT_TRUE(gathered.requires_grad());
      for (size_t n = 0; n < pts.size(); ++n) {
        const torch::Tensor want =
            NaivePatch(map, pts[n].first, pts[n].second, p, stride);
        EXPECT_TRUE(torch::equal(copied[n], want))
            << "copy p=" << p << " stride=" << stride << " point " << n;
        EXPECT_TRUE(torch::equal(gathered[n].detach(), want))
            << "gather p=" << p << " stride=" << stride << " point " << n;
      }
    }
  }
  // The centre sample is still the centre pixel; its neighbour is 3 away.
  const torch::Tensor one =
      PatchSelection(map, torch::tensor({{26.f, 20.f}}), 10, 3);
  EXPECT_TRUE(torch::equal(one[0].select(1, 5).select(1, 5),
                           map.select(1, 20).select(1, 26)));
  EXPECT_TRUE(torch::equal(one[0].select(1, 5).select(1, 6),
                           map.select(1, 20).select(1, 29)));
  EXPECT_THROW(PatchSelection(map, centres, 10, 0), c10::Error);
}

TEST(PatchSelectionTest, GradientOnlyAtPatchPixels) {
  const torch::Tensor map = torch::randn({2, 30, 40}).requires_grad_(true);
  const torch::Tensor centres =
      torch::tensor({{3.f, 4.f}, {39.f, 29.f}, {20.f, 15.f}});
  PatchSelection(map, centres, 10).pow(2).sum().backward();
  const torch::Tensor nonzero = (map.grad().abs().sum(0) > 0);
  EXPECT_TRUE(torch::equal(nonzero, PatchMask(30, 40, centres, 10)));
}

TEST(ContextMapsTest, AddSceneAndMultiSceneSelect) {
  torch::manual_seed(1);
  ContextMaps maps(ContextMapsOptions{.features = 3, .init_std = 0.5});
  EXPECT_EQ(maps->AddScene(20, 30), 0);
  EXPECT_EQ(maps->AddScene(25, 15), 1);
  EXPECT_EQ(maps->AddScene(10, 10), 2);
  ASSERT_EQ(maps->named_parameters().size(), 3u);
  EXPECT_TRUE(maps->named_parameters().contains("map_1"));
  EXPECT_EQ(maps->map(1).sizes(), (std::vector<int64_t>{3, 25, 15}));
  EXPECT_NEAR(maps->map(0).std().item<double>(), 0.5, 0.05);

  const torch::Tensor scene = torch::tensor({1, 0, 2, 1, 0}, torch::kLong);
  const torch::Tensor centres = torch::tensor(
      {{2.f, 3.f}, {29.f, 0.f}, {5.f, 5.f}, {14.f, 24.f}, {10.f, 10.f}});
  const torch::Tensor got = maps->Select(scene, centres, 6);
  for (int64_t n = 0; n < 5; ++n) {
    const torch::Tensor want = PatchSelection(
        maps->map(scene[n].item<int64_t>()), centres.slice(0, n, n + 1), 6);
    EXPECT_TRUE(torch::equal(got[n], want[0])) << n;
  }
  EXPECT_TRUE(got.requires_grad());
  EXPECT_FALSE(
      maps->Select(scene, centres, 6, /*detach=*/true).requires_grad());
}

TEST(SparsityLossTest, KnownMapByHand) {
  // Channel 0: [[0, 1, 3], [2, 2, 0]]; horizontal |diffs| 1 + 2 + 0 + 2 = 5,
  // vertical 2 + 1 + 3 = 6. Channel 1 constant: 0. Mean over 12 elements.
  const torch::Tensor m = torch::tensor({0.f, 1.f, 3.f, 2.f, 2.f, 0.f, 4.f, 4.f,
                                         4.f, 4.f, 4.f, 4.f})
                              .view({1, 2, 2, 3});
  EXPECT_NEAR(SparsityLoss(m, 1.0).item<double>(), 11.0 / 12.0, 1e-6);
  EXPECT_NEAR(SparsityLoss(m, 0.5).item<double>(), 5.5 / 12.0, 1e-6);
  // Same through the paper's two 3x3 kernels as convolutions (zero padding
  // would add border terms; compare on the interior-valid outputs).
  const torch::Tensor kx =
      torch::tensor({0.f, 0.f, 0.f, 1.f, -1.f, 0.f, 0.f, 0.f, 0.f})
          .view({1, 1, 3, 3});
  const torch::Tensor ky =
      torch::tensor({0.f, 1.f, 0.f, 0.f, -1.f, 0.f, 0.f, 0.f, 0.f})
          .view({1, 1, 3, 3});
  const torch::Tensor c0 = m.select(1, 0).unsqueeze(1);  // [1, 1, 2, 3]
  const torch::Tensor gx =
      torch::conv2d(c0, kx, {}, 1, 1).slice(3, 1);  // columns 1..2
  const torch::Tensor gy =
      torch::conv2d(c0, ky, {}, 1, 1).slice(2, 1);  // rows 1
  EXPECT_NEAR((gx.abs().sum() + gy.abs().sum()).item<double>(), 11.0, 1e-6);
}

TEST(LabelLossTest, UnlabelledPixelsContributeNothing) {
  // labels [1, -1, 0, 0], decoded [0.5, 0.5, 7, -3]: (0.5)^2 + (1.5)^2 over 2.
  const torch::Tensor labels =
      torch::tensor({1.f, -1.f, 0.f, 0.f}).view({1, 1, 2, 2});
  torch::Tensor decoded = torch::tensor({0.5f, 0.5f, 7.f, -3.f})
                              .view({1, 1, 2, 2})
                              .requires_grad_(true);
  const torch::Tensor loss = LabelLoss(decoded, labels);
  EXPECT_NEAR(loss.item<double>(), 1.25, 1e-6);
  loss.backward();
  EXPECT_EQ(decoded.grad().view({-1})[2].item<float>(), 0.f);
  EXPECT_EQ(decoded.grad().view({-1})[3].item<float>(), 0.f);
  // Random: changing the decoder output where L = 0 leaves the loss unchanged.
  torch::manual_seed(5);
  const torch::Tensor l = torch::randint(-1, 2, {3, 2, 8, 8}).to(torch::kFloat);
  const torch::Tensor d = torch::randn({3, 2, 8, 8});
  const torch::Tensor d2 =
      torch::where(l == 0, d + 100 * torch::randn_like(d), d);
  EXPECT_EQ(LabelLoss(d, l).item<float>(), LabelLoss(d2, l).item<float>());
  EXPECT_NE(LabelLoss(d, l).item<float>(), LabelLoss(d + 1, l).item<float>());
  EXPECT_EQ(LabelLoss(d, torch::zeros_like(l)).item<float>(), 0.f);
}

TEST(MapNetworksTest, Shapes) {
  torch::manual_seed(2);
  MapDecoderR dr(2);
  EXPECT_EQ(dr(torch::randn({4, 2, 7, 9})).sizes(),
            (std::vector<int64_t>{4, 3, 7, 9}));
  MapDecoderS ds(2);
  EXPECT_EQ(ds(torch::randn({4, 2, 18, 20})).sizes(),
            (std::vector<int64_t>{4, 2, 10, 12}));
  MapEncoderR er(MapEncoderROptions{.map_features = 2, .base_width = 8});
  EXPECT_EQ(er(torch::rand({3, 3, 64, 64})).sizes(),
            (std::vector<int64_t>{3, 2, 64, 64}));
  EXPECT_EQ(er(torch::rand({2, 3, 96, 80})).sizes(),
            (std::vector<int64_t>{2, 2, 96, 80}));
  // ResNet18's layout: 20 convolutions, 4 stages of 2 BasicBlocks.
  int convs = 0;
  for (const auto& m : er->modules(false))
    convs += m->as<torch::nn::Conv2d>() != nullptr;
  EXPECT_EQ(convs,
            20 + 3);  // 17 3x3/7x7 + 3 downsample 1x1, plus the 3-layer head
  MapDecoderP dp(MapDecoderPOptions{});
  EXPECT_EQ(dp(torch::randn({5, 2, 10, 10})).sizes(),
            (std::vector<int64_t>{5, 16}));
}

TEST(MapAuxiliaryTest, LossesFiniteGradientsOnlyAtPatches) {
  torch::manual_seed(4);
  ModelConfig c = SmallConfig();
  ContextMaps maps(
      ContextMapsOptions{.features = c.map_features, .init_std = 0.1});
  maps->AddScene(100, 150);
  maps->AddScene(90, 110);
  MapAuxiliary aux(c);
  std::vector<SceneAuxInputs> in(2);
  in[0].scene = 0;
  in[0].image = torch::rand({3, 100, 150});
  in[0].labels = torch::randint(-1, 2, {2, 100, 150}).to(torch::kFloat);
  in[0].corners = torch::tensor({{0, 0}, {86, 36}}, torch::kLong);
  in[1].scene = 1;
  in[1].image = torch::rand({3, 90, 110});
  in[1].corners =
      SampleAuxCorners(90, 110, 64, 2, at::detail::createCPUGenerator(7));
  const AuxLosses l = aux(*maps, in);
  for (const torch::Tensor& t : {l.image, l.labels, l.sparsity}) {
    ASSERT_EQ(t.dim(), 0);
    EXPECT_TRUE(std::isfinite(t.item<double>()));
    EXPECT_GT(t.item<double>(), 0.0);
  }
  (l.image + l.labels + l.sparsity).backward();
  for (const auto& p : aux->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>())
        << p.key();
  }
  // Scene 0 (labels): patch pixels plus the 4-pixel halo MapDecoder_S reads.
  const torch::Tensor centres0 = torch::tensor({{32.f, 32.f}, {118.f, 68.f}});
  // (Halo pixels reach the loss only through live ReLUs and labelled outputs,
  // so some of them may get exactly 0: check inclusion both ways.)
  const torch::Tensor touched0 = maps->map(0).grad().abs().sum(0) > 0;
  const torch::Tensor inner0 = PatchMask(100, 150, centres0, 64);
  const torch::Tensor outer0 =
      PatchMask(100, 150, centres0, 64, kMapDecoderSHalo);
  EXPECT_TRUE(torch::equal(touched0 & inner0, inner0));
  EXPECT_FALSE((touched0 & ~outer0).any().item<bool>());
  EXPECT_TRUE((touched0 & ~inner0).any().item<bool>());  // the halo is read
  // Scene 1 (no labels): exactly the patches.
  const torch::Tensor centres1 = in[1].corners.to(torch::kFloat) + 32;
  EXPECT_TRUE(torch::equal(maps->map(1).grad().abs().sum(0) > 0,
                           PatchMask(90, 110, centres1, 64)));
  // Corners stay inside the map and are reproducible.
  const torch::Tensor a =
      SampleAuxCorners(50, 40, 32, 50, at::detail::createCPUGenerator(9));
  EXPECT_TRUE(torch::equal(
      a, SampleAuxCorners(50, 40, 32, 50, at::detail::createCPUGenerator(9))));
  EXPECT_LE(a.select(1, 0).max().item<int64_t>(), 8);
  EXPECT_LE(a.select(1, 1).max().item<int64_t>(), 18);
  EXPECT_GE(a.select(1, 0).max().item<int64_t>(), 6);  // the range is used
  EXPECT_GE(a.min().item<int64_t>(), 0);
}

TEST(MapAuxiliaryTest, HaloDecodeEqualsFullMapDecode) {
  torch::manual_seed(8);
  MapDecoderS ds(2);
  const torch::Tensor map = torch::randn({2, 40, 50});
  const torch::Tensor full =
      ds(torch::constant_pad_nd(map, {4, 4, 4, 4}).unsqueeze(0))[0];
  const torch::Tensor corners =
      torch::tensor({{0, 0}, {18, 8}, {45, 35}}, torch::kLong);
  const torch::Tensor patches =
      ds(CropPatches(map, corners - kMapDecoderSHalo, 32 + 8));
  const torch::Tensor want = CropPatches(full, corners, 32);
  // Equal where the patch lies inside the image.
  EXPECT_TRUE(torch::allclose(patches[0], want[0], 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(patches[1], want[1], 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(patches[2].slice(1, 0, 5).slice(2, 0, 5),
                              want[2].slice(1, 0, 5).slice(2, 0, 5), 1e-5,
                              1e-5));
}

TEST(MapAuxiliaryTest, NoLabelsTermWhenDisabled) {
  ModelConfig c = SmallConfig();
  c.use_labels = false;
  ContextMaps maps(ContextMapsOptions{});
  maps->AddScene(70, 70);
  MapAuxiliary aux(c);
  SceneAuxInputs s{.scene = 0,
                   .image = torch::rand({3, 70, 70}),
                   .labels = torch::ones({2, 70, 70}),
                   .corners = torch::tensor({{1, 2}}, torch::kLong)};
  const AuxLosses l = aux(*maps, std::vector<SceneAuxInputs>{s});
  EXPECT_EQ(l.labels.item<float>(), 0.f);
  EXPECT_GT(l.image.item<float>(), 0.f);
}

// Naive PoolHiddenNet: per window, per pair, through the module's own layers.
torch::Tensor NaivePool(PoolHiddenNet& pool, const torch::Tensor& h,
                        const torch::Tensor& pos, const torch::Tensor& scale,
                        const torch::Tensor& sse) {
  auto children = pool->named_children();
  auto emb = children["spatial_embedding"]->as<torch::nn::Linear>();
  auto mlp = std::dynamic_pointer_cast<torch::nn::SequentialImpl>(
      children["mlp_pre_pool"]);
  std::vector<torch::Tensor> rows;
  for (int64_t w = 0; w < sse.size(0); ++w) {
    const int64_t s = sse[w][0].item<int64_t>(), e = sse[w][1].item<int64_t>();
    for (int64_t i = s; i < e; ++i) {
      torch::Tensor best;
      for (int64_t j = s; j < e; ++j) {
        const torch::Tensor rel = ((pos[j] - pos[i]) / scale[i]).unsqueeze(0);
        const torch::Tensor f =
            mlp->forward(torch::cat({emb->forward(rel), h[j].unsqueeze(0)}, 1));
        best = best.defined() ? torch::max(best, f) : f;
      }
      rows.push_back(best);
    }
  }
  return torch::cat(rows);
}

TEST(PoolHiddenNetTest, MatchesNaiveLoopEquivariantAndWindowIndependent) {
  torch::manual_seed(6);
  PoolHiddenNet pool(PoolHiddenNetOptions{.embedding_dim = 16,
                                          .hidden_dim = 32,
                                          .mlp_hidden = 64,
                                          .bottleneck_dim = 8});
  const torch::Tensor sse =
      torch::tensor({0, 3, 3, 4, 4, 8}, torch::kLong).view({3, 2});
  const torch::Tensor h = torch::randn({8, 32});
  const torch::Tensor pos = torch::randn({8, 2}) * 50;
  const torch::Tensor scale =
      torch::tensor({20.f, 20.f, 20.f, 30.f, 25.f, 25.f, 25.f, 25.f});
  const torch::Tensor out = pool(h, pos, scale, sse);
  ASSERT_EQ(out.sizes(), (std::vector<int64_t>{8, 8}));
  EXPECT_TRUE(
      torch::allclose(out, NaivePool(pool, h, pos, scale, sse), 1e-5, 1e-5));
  // Permuting the agents inside window 2 permutes its rows only.
  const torch::Tensor perm =
      torch::tensor({0, 1, 2, 3, 6, 4, 7, 5}, torch::kLong);
  const torch::Tensor out_p =
      pool(h.index_select(0, perm), pos.index_select(0, perm),
           scale.index_select(0, perm), sse);
  EXPECT_TRUE(torch::allclose(out_p, out.index_select(0, perm), 1e-6, 1e-6));
  // Changing window 2 leaves windows 0 and 1 unchanged.
  torch::Tensor h2 = h.clone(), pos2 = pos.clone();
  h2.slice(0, 4) += 3;
  pos2.slice(0, 4) -= 17;
  const torch::Tensor out2 = pool(h2, pos2, scale, sse);
  EXPECT_TRUE(torch::equal(out2.slice(0, 0, 4), out.slice(0, 0, 4)));
  EXPECT_FALSE(torch::equal(out2.slice(0, 4), out.slice(0, 4)));
  // A one-agent window pools over itself only.
  const torch::Tensor single =
      pool(h.slice(0, 3, 4), pos.slice(0, 3, 4), scale.slice(0, 3, 4),
           torch::tensor({0, 1}, torch::kLong).view({1, 2}));
  EXPECT_TRUE(torch::allclose(single, out.slice(0, 3, 4), 1e-6, 1e-6));
}

// SGAN's pooling written out pair by pair from the parameters, without the
// module's forward: feat_ij = ReLU(W2 ReLU(W1 [A rel_ij + a; h_j] + b1) + b2),
// rel_ij = (pos_j - pos_i) / scale_i, pool_i = max_j feat_ij.
torch::Tensor PerPairPool(PoolHiddenNet& pool, const torch::Tensor& h,
                          const torch::Tensor& pos, const torch::Tensor& scale,
                          const torch::Tensor& sse) {
  auto params = pool->named_parameters();
  const torch::Tensor a_w = params["spatial_embedding.weight"];
  const torch::Tensor a_b = params["spatial_embedding.bias"];
  const torch::Tensor w1 = params["mlp_pre_pool.0.weight"];
  const torch::Tensor b1 = params["mlp_pre_pool.0.bias"];
  const torch::Tensor w2 = params["mlp_pre_pool.2.weight"];
  const torch::Tensor b2 = params["mlp_pre_pool.2.bias"];
  std::vector<torch::Tensor> rows;
  for (int64_t w = 0; w < sse.size(0); ++w) {
    const int64_t s = sse[w][0].item<int64_t>(), e = sse[w][1].item<int64_t>();
    for (int64_t i = s; i < e; ++i) {
      std::vector<torch::Tensor> feats;
      for (int64_t j = s; j < e; ++j) {
        const torch::Tensor rel = (pos[j] - pos[i]) / scale[i];
        const torch::Tensor x = torch::cat({torch::mv(a_w, rel) + a_b, h[j]});
        feats.push_back(
            torch::relu(torch::mv(w2, torch::relu(torch::mv(w1, x) + b1)) +
                        b2));
      }
      rows.push_back(std::get<0>(torch::stack(feats).max(0)));
    }
  }
  return torch::stack(rows);
}

TEST(PoolHiddenNetTest, DecomposedFirstLayerEqualsPerPairForwardAndGradient) {
  torch::manual_seed(16);
  PoolHiddenNet pool(PoolHiddenNetOptions{.embedding_dim = 16,
                                          .hidden_dim = 32,
                                          .mlp_hidden = 512,
                                          .bottleneck_dim = 8});
  // Uneven windows, two of one agent, one of 30 (900 pairs: the no-grad path
  // runs in chunks of 512 pairs that split an agent's pairs); scales differ
  // inside a window; positions far from the origin as in real pixels.
  const torch::Tensor sse =
      torch::tensor({0, 1, 1, 4, 4, 5, 5, 35, 35, 37}, torch::kLong)
          .view({5, 2});
  const int64_t b = 37;
  const torch::Tensor h = torch::randn({b, 32}).requires_grad_(true);
  const torch::Tensor pos = torch::randn({b, 2}) * 40 + 500;
  const torch::Tensor scale = torch::rand({b}) * 20 + 5;
  const torch::Tensor weights = torch::randn({b, 8});

  const torch::Tensor got = pool(h, pos, scale, sse);
  const torch::Tensor want = PerPairPool(pool, h, pos, scale, sse);
  ASSERT_EQ(got.sizes(), (std::vector<int64_t>{b, 8}));
  EXPECT_TRUE(torch::allclose(got, want, 1e-5, 1e-5))
      << (got - want).abs().max().item<float>();
  // Both halves of the max are active (not all-zero features).
  EXPECT_GT((got > 0).sum().item<int64_t>(), b * 2);

  // Gradients w.r.t. the hidden states and every parameter.
  std::vector<torch::Tensor> inputs = {h};
  for (const auto& p : pool->parameters()) inputs.push_back(p);
  const std::vector<torch::Tensor> g_got =
      torch::autograd::grad({(got * weights).sum()}, inputs);
  const std::vector<torch::Tensor> g_want =
      torch::autograd::grad({(want * weights).sum()}, inputs);
  ASSERT_EQ(g_got.size(), g_want.size());
  for (size_t k = 0; k < g_got.size(); ++k) {
    EXPECT_TRUE(torch::allclose(g_got[k], g_want[k], 1e-4, 1e-5))
        << "gradient " << k << ": max diff "
        << (g_got[k] - g_want[k]).abs().max().item<float>();
    EXPECT_GT(g_want[k].abs().sum().item<float>(), 0.f) << "gradient " << k;
  }

  // Without autograd (the serving path, chunked) the same values.
  torch::Tensor no_grad;
  {
    torch::NoGradGuard guard;
    no_grad = pool(h, pos, scale, sse);
  }
  EXPECT_FALSE(no_grad.requires_grad());
  EXPECT_TRUE(torch::allclose(no_grad, want, 1e-5, 1e-5));
  {
    c10::InferenceMode guard;
    EXPECT_TRUE(torch::allclose(pool(h.detach(), pos, scale, sse),
                                want.detach(), 1e-5, 1e-5));
  }
}

TEST(MapDecoderPTest, NoGradPathEqualsAutogradPath) {
  torch::manual_seed(17);
  MapDecoderP dp(MapDecoderPOptions{});
  // Non-zero pixelwise biases so that the ReLUs cut in both directions.
  {
    torch::NoGradGuard guard;
    for (auto& p : dp->parameters()) p.add_(torch::randn_like(p) * 0.1);
  }
  // 300 patches: more than one chunk of 128, and a partial one.
  const torch::Tensor patches = torch::randn({300, 2, 10, 10});
  const torch::Tensor want = dp(patches);
  ASSERT_TRUE(want.requires_grad());
  torch::NoGradGuard guard;
  const torch::Tensor got = dp(patches);
  EXPECT_FALSE(got.requires_grad());
  EXPECT_TRUE(torch::allclose(got, want, 1e-5, 1e-5))
      << (got - want).abs().max().item<float>();
  // An odd patch size (9 x 9 = 81 pixels, not a multiple of the 8 lanes).
  MapDecoderP dp9(MapDecoderPOptions{.patch_size = 9});
  const torch::Tensor p9 = torch::randn({5, 2, 9, 9});
  const torch::Tensor got9 = dp9(p9);
  torch::Tensor want9;
  {
    torch::AutoGradMode on(true);
    want9 = dp9(p9);
  }
  EXPECT_TRUE(torch::allclose(got9, want9, 1e-5, 1e-5));
}

TEST(PatchSelectionTest, NoGradCropEqualsGatherCrop) {
  torch::manual_seed(18);
  const torch::Tensor map = torch::randn({2, 20, 30}).requires_grad_(true);
  const torch::Tensor corners =
      torch::tensor({{0, 0}, {-4, -3}, {25, 15}, {-20, 3}, {5, 40}, {29, 19}},
                    torch::kLong);
  const torch::Tensor gather = CropPatches(map, corners, 10);
  ASSERT_TRUE(gather.requires_grad());
  torch::NoGradGuard guard;
  EXPECT_TRUE(torch::equal(CropPatches(map, corners, 10), gather.detach()));
}

TEST(GeneratorTest, ShapesAndFiniteGradientsReachMapOnlyAtUsedPatches) {
  torch::manual_seed(10);
  const ModelConfig c = SmallConfig();
  ContextMaps maps = TwoMaps(c);
  TrajectoryGenerator g(c);
  RandomizeOutputLayer(g);
  const TrajectoryBatch batch = MakeBatch({3, 1, 2}, c.obs_len, c.pred_len);
  ASSERT_TRUE(ValidateBatch(batch, c.obs_len, c.pred_len, true, 2).ok());
  const torch::Tensor pred = g(batch, maps.get());
  ASSERT_EQ(pred.sizes(), (std::vector<int64_t>{c.pred_len, 6, 2}));
  ASSERT_TRUE(torch::isfinite(pred).all().item<bool>());
  TrajectoryL2Loss(pred, batch.pred_rel, batch.scale).backward();
  for (const auto& p : g->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>())
        << p.key();
    EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
  }
  for (int64_t s = 0; s < 2; ++s) {
    const torch::Tensor rows = (batch.scene == s).nonzero().select(1, 0);
    const torch::Tensor centres =
        batch.obs_abs.index_select(1, rows).reshape({-1, 2});
    const torch::Tensor touched = maps->map(s).grad().abs().sum(0) > 0;
    const torch::Tensor mask = PatchMask(60, 80, centres, c.patch_size);
    // Nothing outside the patches; (nearly) everything inside them (a pixel
    // whose ReLUs are all inactive may get an exact 0).
    EXPECT_FALSE((touched & ~mask).any().item<bool>()) << s;
    EXPECT_GT((touched & mask).sum().item<double>(),
              0.95 * mask.sum().item<double>())
        << s;
  }
}

// patch_stride reaches the generator's read: with stride 3 the maps'
// gradient lands exactly on the dilated grid around each observed position
// (every third pixel of a 28 x 28 window), and MapDecoder_P's input size is
// that of stride 1.
TEST(GeneratorTest, PatchStrideReadsTheDilatedGrid) {
  torch::manual_seed(17);
  ModelConfig c = SmallConfig();
  c.patch_stride = 3;
  ContextMaps maps(
      ContextMapsOptions{.features = c.map_features, .init_std = 0.1});
  maps->AddScene(120, 160);
  const TrajectoryBatch batch =
      MakeBatch({3}, c.obs_len, c.pred_len, /*num_scenes=*/1, /*seed=*/5,
                /*width=*/160, /*height=*/120);
  TrajectoryGenerator g(c);
  RandomizeOutputLayer(g);
  TrajectoryL2Loss(g(batch, maps.get()), batch.pred_rel, batch.scale)
      .backward();
  const torch::Tensor centres = batch.obs_abs.reshape({-1, 2});
  // The pixels a naive stride-3 read touches.
  torch::Tensor grid = torch::zeros({120, 160}, torch::kBool);
  for (int64_t n = 0; n < centres.size(0); ++n) {
    const int64_t cx = static_cast<int64_t>(
        std::floor(centres[n][0].item<double>() + 0.5));
    const int64_t cy = static_cast<int64_t>(
        std::floor(centres[n][1].item<double>() + 0.5));
    for (int64_t r = 0; r < c.patch_size; ++r) {
      for (int64_t q = 0; q < c.patch_size; ++q) {
        const int64_t row = cy + (r - c.patch_size / 2) * 3;
        const int64_t col = cx + (q - c.patch_size / 2) * 3;
        if (row >= 0 && row < 120 && col >= 0 && col < 160)
          grid[row][col] = true;
      }
    }
  }
  const torch::Tensor touched = maps->map(0).grad().abs().sum(0) > 0;
  EXPECT_FALSE((touched & ~grid).any().item<bool>());
  EXPECT_GT((touched & grid).sum().item<double>(),
            0.95 * grid.sum().item<double>());
  // Wider than the stride-1 window (the 10 x 10 crops cover fewer pixels
  // than the dilated grid spans), at the same number of samples per patch.
  const torch::Tensor crop = PatchMask(120, 160, centres, c.patch_size);
  EXPECT_TRUE((grid & ~crop).any().item<bool>());
  const auto plain = TrajectoryGenerator(SmallConfig())->named_parameters();
  for (const auto& p : g->named_parameters()) {
    EXPECT_EQ(p.value().sizes(), plain[p.key()].sizes()) << p.key();
  }
}

// decoder_map_read: the decoder reads the map where its prediction has got
// to, so the maps' gradient reaches the patches along the predicted path
// (and nowhere else), the decoder's input grows by E_m, and inference (no
// autograd, the copy paths) predicts the same as training mode.
TEST(GeneratorTest, DecoderMapReadReadsTheMapAlongThePrediction) {
  torch::manual_seed(18);
  ModelConfig c = SmallConfig();
  c.decoder_map_read = true;
  ContextMaps maps(
      ContextMapsOptions{.features = c.map_features, .init_std = 0.1});
  maps->AddScene(120, 160);
  const TrajectoryBatch batch =
      MakeBatch({3}, c.obs_len, c.pred_len, /*num_scenes=*/1, /*seed=*/6,
                /*width=*/160, /*height=*/120);
  TrajectoryGenerator g(c);
  RandomizeOutputLayer(g);
  const torch::Tensor z = SampleNoise(c, batch);
  const torch::Tensor pred = g(batch, maps.get(), z);
  TrajectoryL2Loss(pred, batch.pred_rel, batch.scale).backward();
  // The decoder's read positions: the last observed one, then each
  // predicted position but the last.
  const torch::Tensor last = batch.obs_abs.select(0, c.obs_len - 1);
  const torch::Tensor reached =
      last.unsqueeze(0) + pred.detach().cumsum(0).slice(0, 0, c.pred_len - 1);
  const torch::Tensor observed = batch.obs_abs.reshape({-1, 2});
  const torch::Tensor along = torch::cat({observed, reached.reshape({-1, 2})});
  const torch::Tensor touched = maps->map(0).grad().abs().sum(0) > 0;
  const torch::Tensor read = PatchMask(120, 160, along, c.patch_size);
  EXPECT_FALSE((touched & ~read).any().item<bool>());
  EXPECT_GT((touched & read).sum().item<double>(),
            0.95 * read.sum().item<double>());
  // Beyond the observed patches: the prediction's own.
  const torch::Tensor obs_only = PatchMask(120, 160, observed, c.patch_size);
  EXPECT_GT((touched & ~obs_only).sum().item<int64_t>(), 50);

  const auto plain = TrajectoryGenerator(SmallConfig())->named_parameters();
  for (const auto& p : g->named_parameters()) {
    const std::string& key = p.key();
    if (key == "decoder.weight_ih") {
      EXPECT_EQ(p.value().size(1), plain[key].size(1) + c.map_embedding_dim);
    } else {
      EXPECT_EQ(p.value().sizes(), plain[key].sizes()) << key;
    }
  }
  torch::InferenceMode inference;
  EXPECT_TRUE(
      torch::allclose(g(batch, maps.get(), z), pred.detach(), 1e-5, 1e-4));
}

// map_predictor_grad scales only the gradient that L_traj sends into the
// maps: the predictions and the networks' gradients stay the same, the maps'
// gradient is 0 at 0 and exactly half at 0.5.
TEST(GeneratorTest, MapPredictorGradScalesOnlyTheMapsGradient) {
  const TrajectoryBatch batch = MakeBatch({3, 2}, 10, 8);
  struct Run {
    torch::Tensor pred, map_grad, net_grad;
  };
  auto run = [&](double share) {
    torch::manual_seed(16);
    ModelConfig c = SmallConfig();
    c.map_predictor_grad = share;
    ContextMaps maps = TwoMaps(c);
    TrajectoryGenerator g(c);
    RandomizeOutputLayer(g);
    const torch::Tensor z = SampleNoise(c, batch);
    Run r;
    r.pred = g(batch, maps.get(), z);
    TrajectoryL2Loss(r.pred, batch.pred_rel, batch.scale).backward();
    // At 0 the maps are not in the graph: no gradient at all.
    auto grad_or_zero = [&](int64_t s) {
      const torch::Tensor& m = maps->map(s);
      return m.grad().defined() ? m.grad().flatten()
                                : torch::zeros({m.numel()});
    };
    r.map_grad = torch::cat({grad_or_zero(0), grad_or_zero(1)});
    std::vector<torch::Tensor> grads;
    for (const auto& p : g->parameters()) grads.push_back(p.grad().flatten());
    r.net_grad = torch::cat(grads);
    return r;
  };
  const Run full = run(1.0), half = run(0.5), none = run(0.0);
  ASSERT_GT(full.map_grad.abs().sum().item<double>(), 0.0);
  for (const Run* r : {&half, &none}) {
    EXPECT_TRUE(torch::equal(r->pred, full.pred));
    EXPECT_TRUE(torch::allclose(r->net_grad, full.net_grad, 1e-5, 1e-7));
  }
  EXPECT_TRUE(torch::allclose(half.map_grad, 0.5 * full.map_grad, 1e-5, 1e-9));
  EXPECT_EQ(none.map_grad.abs().sum().item<double>(), 0.0);
}

TEST(GeneratorTest, NoiseControlsOutputAndAllRowsRun) {
  torch::manual_seed(11);
  const TrajectoryBatch batch = MakeBatch({2, 3}, 10, 8);
  for (const char* row :
       {"sgan", "sgan-p", "ours", "ours-no-pooling", "ours-no-labels"}) {
    RowSetup setup(row);
    const ModelConfig& c = setup.config;
    ContextMapsImpl* m = setup.used_maps();
    TrajectoryGenerator g(c);
    RandomizeOutputLayer(g);
    const torch::Tensor z = SampleNoise(c, batch);
    ASSERT_EQ(z.sizes(), (std::vector<int64_t>{2, 8}))
        << row;  // global: one per window
    const torch::Tensor a = g(batch, m, z), b = g(batch, m, z);
    EXPECT_TRUE(torch::equal(a, b)) << row;
    EXPECT_FALSE(torch::equal(a, g(batch, m, z + 1))) << row;
  }
  ModelConfig per_agent = SmallConfig();
  per_agent.noise_mix = NoiseMix::kPerAgent;
  EXPECT_EQ(SampleNoise(per_agent, batch).sizes(),
            (std::vector<int64_t>{5, 8}));
  per_agent.noise_dim = 0;
  EXPECT_FALSE(SampleNoise(per_agent, batch).defined());
}

// ForwardSamples (one batched pass for K samples) gives, sample by sample,
// what K separate forward() calls give with the same noise, for every row,
// per-agent noise and the decoder's map read; its samples differ.
TEST(GeneratorTest, ForwardSamplesEqualsSeparateForwards) {
  torch::manual_seed(12);
  const TrajectoryBatch batch = MakeBatch({2, 3, 1}, 10, 8);
  struct Case {
    const char* row;
    bool per_agent;
    bool decoder_map_read;
  };
  for (const Case& k : {Case{"sgan", false, false},
                        Case{"sgan-p", true, false},
                        Case{"ours", false, false},
                        Case{"ours", true, true}}) {
    RowSetup setup(k.row);
    setup.config.noise_mix =
        k.per_agent ? NoiseMix::kPerAgent : NoiseMix::kGlobal;
    setup.config.decoder_map_read = k.decoder_map_read;
    const ModelConfig& c = setup.config;
    TrajectoryGenerator g(c);
    RandomizeOutputLayer(g);
    std::vector<torch::Tensor> draws;
    for (int i = 0; i < 5; ++i) draws.push_back(SampleNoise(c, batch));
    const torch::Tensor z = torch::stack(draws);
    const torch::Tensor all = g->ForwardSamples(batch, setup.used_maps(), 5, z);
    ASSERT_EQ(all.sizes(), (std::vector<int64_t>{5, 8, 6, 2})) << k.row;
    for (int i = 0; i < 5; ++i) {
      const torch::Tensor one = g(batch, setup.used_maps(), z[i]);
      EXPECT_TRUE(torch::allclose(all[i], one, 1e-5, 1e-4))
          << k.row << " sample " << i << " max diff "
          << (all[i] - one).abs().max().item<double>();
    }
    // Final positions of sample 0 and 1 differ for every agent.
    const torch::Tensor final_gap =
        (all[0].sum(0) - all[1].sum(0)).norm(2, -1);  // [B]
    EXPECT_GT(final_gap.min().item<double>(), 1e-4) << k.row;
  }
}

// Without autograd the generator runs its LSTMs through LstmKernel (and the
// decoder's input layer folded into the cell); the answers are LibTorch's
// modules' answers (autograd on) up to float rounding, for every row, both
// decoders, and batches above and below the kernel's block of four rows.
// Under InferenceMode the generator runs GeneratorKernel (whole pass) or,
// with decoder map reads, the LstmKernels inside the LibTorch pass; both
// must give the autograd path's answer on every row of the paper's table,
// with per-window and per-agent noise, dilated patches, patch offsets and
// patches that cross the map's border (60 x 80 maps, agents all over).
TEST(GeneratorTest, InferencePathEqualsTheAutogradPath) {
  torch::manual_seed(21);
  struct Case {
    const char* row;
    bool residual;
    bool decoder_map_read;
    std::vector<int64_t> windows;
    bool per_agent_noise = false;
    int64_t patch_stride = 1;
    bool patch_offset = false;
    int64_t samples = 3;
  };
  for (const Case& k :
       {Case{"sgan", true, false, {2, 3, 1}}, Case{"sgan-p", false, false, {1}},
        Case{"sgan-p", true, false, {4, 1}, true, 1, false, 1},
        Case{"ours", true, false, {7, 5, 9}}, Case{"ours", false, false, {4}},
        Case{"ours", true, false, {1, 6}, true, 2, true},
        Case{"ours", false, false, {3}, false, 3, false, 1},
        Case{"ours", true, true, {3, 2}}}) {
    TrajectoryBatch batch = MakeBatch(k.windows, 10, 8);
    if (k.patch_offset) {
      batch.patch_offset =
          torch::randn_like(batch.obs_abs) * 4.0;  // [O, B, 2] pixels
    }
    RowSetup setup(k.row);
    setup.config.residual_decoder = k.residual;
    setup.config.decoder_map_read = k.decoder_map_read;
    setup.config.patch_stride = k.patch_stride;
    if (k.per_agent_noise) setup.config.noise_mix = NoiseMix::kPerAgent;
    const ModelConfig& c = setup.config;
    TrajectoryGenerator g(c);
    RandomizeOutputLayer(g);
    EXPECT_EQ(g->RunsWholeKernel(), !k.decoder_map_read) << k.row;
    std::vector<torch::Tensor> draws;
    for (int i = 0; i < k.samples; ++i) draws.push_back(SampleNoise(c, batch));
    const torch::Tensor z = torch::stack(draws);
    const torch::Tensor with_grad =
        g->ForwardSamples(batch, setup.used_maps(), k.samples, z).detach();
    torch::Tensor inference;
    {
      c10::InferenceMode guard;
      inference = g->ForwardSamples(batch, setup.used_maps(), k.samples, z);
    }
    ASSERT_EQ(inference.sizes(), with_grad.sizes()) << k.row;
    const double diff = (inference - with_grad).abs().max().item<double>();
    const double size = with_grad.abs().max().item<double>();
    EXPECT_LT(diff, 1e-5 * std::max(1.0, size))
        << k.row << " residual " << k.residual << " map read "
        << k.decoder_map_read << " stride " << k.patch_stride << ": max diff "
        << diff << " of " << size;
    // Not a trivially equal pair: the outputs move.
    EXPECT_GT(size, 1e-3) << k.row;
  }
}

// The kernels follow the weights: after an in-place write (what loading and
// optimiser steps do) the inference pass gives the new weights' answer.
TEST(GeneratorTest, InferencePathFollowsInPlaceWeightChanges) {
  torch::manual_seed(22);
  const TrajectoryBatch batch = MakeBatch({3, 2}, 10, 8);
  RowSetup setup("ours");
  TrajectoryGenerator g(setup.config);
  RandomizeOutputLayer(g);
  const torch::Tensor z = torch::stack({SampleNoise(setup.config, batch)});
  const auto infer = [&] {
    c10::InferenceMode guard;
    return g->ForwardSamples(batch, setup.used_maps(), 1, z);
  };
  const torch::Tensor before = infer();
  {
    torch::NoGradGuard no_grad;
    for (torch::Tensor& p : g->parameters()) p.mul_(1.1);
  }
  const torch::Tensor after = infer();
  const torch::Tensor expected =
      g->ForwardSamples(batch, setup.used_maps(), 1, z).detach();
  EXPECT_GT((after - before).abs().max().item<double>(), 1e-3);
  EXPECT_LT((after - expected).abs().max().item<double>(),
            1e-5 * std::max(1.0, expected.abs().max().item<double>()));
}

// The variety loss trains on the best of the k samples only: on a one-window
// batch its gradient (w.r.t. every generator parameter) is the plain
// trajectory loss's gradient of the best sample alone, and the other samples
// get no gradient at all.
TEST(LossesTest, VarietyGradientFlowsOnlyThroughTheBestSample) {
  torch::manual_seed(16);
  const TrajectoryBatch batch = MakeBatch({3}, 10, 8);
  RowSetup setup("sgan-p");
  const ModelConfig& c = setup.config;
  TrajectoryGenerator g(c);
  RandomizeOutputLayer(g, 0.5);
  std::vector<torch::Tensor> draws;
  for (int i = 0; i < 4; ++i) draws.push_back(SampleNoise(c, batch));
  const torch::Tensor z = torch::stack(draws);

  torch::Tensor samples = g->ForwardSamples(batch, nullptr, 4, z);
  samples.retain_grad();
  const torch::Tensor variety = VarietyL2Loss(samples, batch.pred_rel,
                                              batch.scale, batch.seq_start_end);
  // The best sample by hand: the smallest plain loss of the one window.
  int best = -1;
  double best_loss = 0;
  for (int i = 0; i < 4; ++i) {
    const double l =
        TrajectoryL2Loss(samples[i].detach(), batch.pred_rel, batch.scale)
            .item<double>();
    if (best < 0 || l < best_loss) best = i, best_loss = l;
  }
  ASSERT_GE(best, 0);
  EXPECT_NEAR(variety.item<double>(), best_loss, 1e-4 * best_loss);
  g->zero_grad();
  variety.backward();
  for (int i = 0; i < 4; ++i) {
    const double norm = samples.grad()[i].abs().sum().item<double>();
    if (i == best) {
      EXPECT_GT(norm, 0.0);
    } else {
      EXPECT_EQ(norm, 0.0) << "sample " << i;
    }
  }
  std::vector<torch::Tensor> variety_grads;
  for (const auto& p : g->parameters()) variety_grads.push_back(p.grad().clone());

  g->zero_grad();
  TrajectoryL2Loss(g(batch, nullptr, z[best]), batch.pred_rel, batch.scale)
      .backward();
  const auto params = g->parameters();
  double total = 0;
  for (size_t i = 0; i < params.size(); ++i) {
    total += variety_grads[i].abs().sum().item<double>();
    EXPECT_TRUE(torch::allclose(variety_grads[i], params[i].grad(), 1e-4, 1e-5))
        << "parameter " << i;
  }
  EXPECT_GT(total, 0.0);
}

// The residual decoder (docs/model.md): an untrained generator predicts
// constant velocity exactly, whatever the noise, maps and pooling; once
// hidden2pos is non-zero every step is the previous one plus its output, and
// the SGAN parameterisation (residual_decoder = false) does not start at CV.
TEST(GeneratorTest, ResidualDecoderStartsAtConstantVelocity) {
  torch::manual_seed(14);
  const TrajectoryBatch batch = MakeBatch({2, 3}, 10, 8);
  const torch::Tensor last = batch.obs_rel.select(0, 9);  // [B, 2] pixels
  for (const char* row :
       {"sgan", "sgan-p", "ours", "ours-no-pooling", "ours-no-labels"}) {
    RowSetup setup(row);
    const ModelConfig& c = setup.config;
    ASSERT_TRUE(c.residual_decoder) << row;  // the default
    ContextMapsImpl* m = setup.used_maps();
    TrajectoryGenerator g(c);
    const torch::Tensor pred = g(batch, m, SampleNoise(c, batch) * 3);
    for (int k = 0; k < c.pred_len; ++k) {
      EXPECT_TRUE(torch::allclose(pred[k], last, 1e-5, 1e-4)) << row << k;
    }
    // Trained away from CV: the steps change, and gradients reach the LSTMs.
    RandomizeOutputLayer(g);
    const torch::Tensor moved = g(batch, m, SampleNoise(c, batch));
    EXPECT_GT((moved - last.unsqueeze(0)).abs().max().item<double>(), 0.1)
        << row;
    TrajectoryL2Loss(moved, batch.pred_rel, batch.scale).backward();
    for (const auto& p : g->named_parameters()) {
      if (p.key().rfind("decoder.", 0) != 0) continue;
      EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0)
          << row << " " << p.key();
    }
  }
  ModelConfig sgan = SmallConfig();
  sgan.residual_decoder = false;
  TrajectoryGenerator g(sgan);
  ContextMaps maps(ContextMapsOptions{});
  maps->AddScene(60, 80);
  maps->AddScene(60, 80);
  const torch::Tensor pred = g(batch, maps.get());
  EXPECT_GT((pred - last.unsqueeze(0)).abs().max().item<double>(), 0.1);
}

// TrajectoryBatch::patch_offset (the trainer's patch jitter) moves where the
// generator reads map patches and nothing else; a bad shape is named.
TEST(GeneratorTest, PatchOffsetMovesOnlyTheMapReads) {
  torch::manual_seed(15);
  TrajectoryBatch batch = MakeBatch({2, 3}, 10, 8);
  const torch::Tensor offset = torch::randn({10, 5, 2}) * 6;
  for (const char* row : {"ours", "sgan-p"}) {
    RowSetup setup(row);
    const ModelConfig& c = setup.config;
    ContextMapsImpl* m = setup.used_maps();
    TrajectoryGenerator g(c);
    RandomizeOutputLayer(g);
    const torch::Tensor z = SampleNoise(c, batch);
    TrajectoryBatch jittered = batch;
    jittered.patch_offset = offset;
    TrajectoryBatch zero = batch;
    zero.patch_offset = torch::zeros_like(offset);
    const torch::Tensor plain = g(batch, m, z);
    EXPECT_TRUE(torch::equal(plain, g(zero, m, z))) << row;
    // Only the map reads move: with maps the output changes, without it not.
    EXPECT_EQ(torch::equal(plain, g(jittered, m, z)), !c.use_maps) << row;
  }
  batch.patch_offset = torch::zeros({9, 5, 2});
  const absl::Status bad = ValidateBatch(batch, 10, 8, true, 2);
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("patch_offset"), std::string::npos) << bad;
}

TEST(GeneratorTest, SingleAgentBatch) {
  torch::manual_seed(12);
  const ModelConfig c = SmallConfig();
  ContextMaps maps(ContextMapsOptions{});
  maps->AddScene(60, 80);
  TrajectoryGenerator g(c);
  TrajectoryDiscriminator d(c);
  const TrajectoryBatch batch = MakeBatch({1}, c.obs_len, c.pred_len, 1);
  const torch::Tensor pred = g(batch, maps.get());
  ASSERT_EQ(pred.sizes(), (std::vector<int64_t>{c.pred_len, 1, 2}));
  const torch::Tensor logits =
      d(FullFakeAbs(batch, pred), FullFakeRel(batch, pred), batch, maps.get());
  ASSERT_EQ(logits.sizes(), (std::vector<int64_t>{1}));
  (GeneratorAdversarialLoss(logits) +
   TrajectoryL2Loss(pred, batch.pred_rel, batch.scale))
      .backward();
  EXPECT_TRUE(torch::isfinite(maps->map(0).grad()).all().item<bool>());
}

TEST(GeneratorTest, PermutingAgentsOfAWindowPermutesPredictions) {
  torch::manual_seed(13);
  const ModelConfig c = SmallConfig();
  ContextMaps maps(ContextMapsOptions{});
  maps->AddScene(60, 80);
  maps->AddScene(60, 80);
  TrajectoryGenerator g(c);
  TrajectoryBatch batch = MakeBatch({3, 2}, c.obs_len, c.pred_len);
  const torch::Tensor z = SampleNoise(c, batch);
  const torch::Tensor out = g(batch, maps.get(), z);
  const torch::Tensor perm = torch::tensor({2, 0, 1, 4, 3}, torch::kLong);
  TrajectoryBatch p = batch;
  p.obs_abs = batch.obs_abs.index_select(1, perm);
  p.obs_rel = batch.obs_rel.index_select(1, perm);
  p.scene = batch.scene.index_select(0, perm);
  p.scale = batch.scale.index_select(0, perm);
  EXPECT_TRUE(torch::allclose(g(p, maps.get(), z), out.index_select(1, perm),
                              1e-5, 1e-5));
}

TEST(DiscriminatorTest, ShapesLinearLogitsAndNoMapGradient) {
  torch::manual_seed(14);
  const ModelConfig c = SmallConfig();
  ContextMaps maps(ContextMapsOptions{});
  maps->AddScene(60, 80);
  maps->AddScene(60, 80);
  TrajectoryDiscriminator d(c);
  const TrajectoryBatch batch = MakeBatch({4, 1, 3, 2}, c.obs_len, c.pred_len);
  const torch::Tensor real =
      d(FullRealAbs(batch), FullRealRel(batch), batch, maps.get());
  ASSERT_EQ(real.sizes(), (std::vector<int64_t>{10}));
  // A linear last layer: logits of both signs are possible (SGAN's ReLU bug).
  const torch::Tensor shifted =
      d(FullRealAbs(batch), FullRealRel(batch) * 5, batch, maps.get());
  EXPECT_LT(torch::min(real.min(), shifted.min()).item<float>(), 0.f);
  DiscriminatorLoss(real, shifted).backward();
  EXPECT_FALSE(maps->map(0).grad().defined());
  EXPECT_FALSE(maps->map(1).grad().defined());
  for (const auto& p : d->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>())
        << p.key();
  }
}

TEST(LossesTest, AdversarialAndTrajectoryValues) {
  const torch::Tensor logits = torch::tensor({0.f, 2.f});
  // BCE(x, y) = log(1 + e^x) - x y.
  const double l0 = std::log(2.0), l2 = std::log(1 + std::exp(2.0));
  EXPECT_NEAR(GeneratorAdversarialLoss(logits).item<double>(),
              (l0 + l2 - 2.0) / 2, 1e-6);
  const double real = (l0 + l2 - 0.9 * 2) / 2, fake = (l0 + l2) / 2;
  EXPECT_NEAR(DiscriminatorLoss(logits, logits).item<double>(), real + fake,
              1e-6);

  // Two agents, P = 2: errors (3, 4) at one step for agent 0, 0 for agent 1.
  torch::Tensor gt = torch::zeros({2, 2, 2});
  torch::Tensor pred = gt.clone();
  pred[1][0][0] = 3;
  pred[1][0][1] = 4;
  const torch::Tensor scale = torch::tensor({5.f, 10.f});
  EXPECT_NEAR(TrajectoryL2Loss(pred, gt, scale).item<double>(), 25.0 / 2, 1e-6);
  EXPECT_NEAR(TrajectoryL2Loss(pred, gt, scale, false).item<double>(), 1.0 / 2,
              1e-6);
}

TEST(LossesTest, AdeLossIsTheMeanPositionError) {
  // Two agents, P = 2: a displacement error (3, 4) at the first step moves
  // every later position of agent 0 by 5 px; agent 1 is exact.
  torch::Tensor gt = torch::zeros({2, 2, 2});
  torch::Tensor pred = gt.clone();
  pred[0][0][0] = 3;
  pred[0][0][1] = 4;
  const torch::Tensor scale = torch::tensor({5.f, 10.f});
  EXPECT_NEAR(TrajectoryL2Loss(pred, gt, scale, true, /*ade=*/true)
                  .item<double>(),
              5.0 / 2, 1e-5);
  EXPECT_NEAR(TrajectoryL2Loss(pred, gt, scale, false, /*ade=*/true)
                  .item<double>(),
              1.0 / 2, 1e-5);
  // The squared loss on displacements sees the same error once.
  EXPECT_NEAR(TrajectoryL2Loss(pred, gt, scale).item<double>(), 25.0 / 2,
              1e-5);

  // Random trajectories against a loop over absolute positions.
  torch::manual_seed(16);
  const torch::Tensor g = torch::randn({8, 3, 2}) * 4;
  const torch::Tensor q = g + torch::randn({8, 3, 2});
  double expected = 0;
  for (int64_t b = 0; b < 3; ++b) {
    double px = 0, py = 0, gx = 0, gy = 0;
    for (int64_t t = 0; t < 8; ++t) {
      px += q[t][b][0].item<double>();
      py += q[t][b][1].item<double>();
      gx += g[t][b][0].item<double>();
      gy += g[t][b][1].item<double>();
      expected += std::hypot(px - gx, py - gy) / (8 * 3);
    }
  }
  const torch::Tensor ones = torch::ones({3});
  EXPECT_NEAR(TrajectoryL2Loss(q, g, ones, true, true).item<double>(),
              expected, 1e-4);
  const torch::Tensor sse =
      torch::tensor({0, 1, 1, 3}, torch::kLong).view({2, 2});
  EXPECT_NEAR(VarietyL2Loss(q.unsqueeze(0), g, ones, sse, true, true, true)
                  .item<double>(),
              expected, 1e-4);

  // Exact predictions: zero loss and a finite (zero) gradient.
  torch::Tensor exact = g.clone().requires_grad_(true);
  const torch::Tensor zero = TrajectoryL2Loss(exact, g, ones, true, true);
  zero.backward();
  EXPECT_NEAR(zero.item<double>(), 0.0, 1e-5);
  EXPECT_TRUE(torch::isfinite(exact.grad()).all().item<bool>());
  EXPECT_NEAR(exact.grad().abs().max().item<double>(), 0.0, 1e-6);
}

TEST(LossesTest, OffWalkableLossReadsEachAgentsSceneAtItsPoints) {
  // Scene 0: density 1 on column 2 of a 4 x 5 image; scene 1: none.
  torch::Tensor d0 = torch::zeros({4, 5});
  d0.select(1, 2).fill_(1);
  const std::vector<torch::Tensor> density = {d0, torch::Tensor()};
  // Agents 0, 1 in scene 0, agent 2 in scene 1; two steps each.
  torch::Tensor abs = torch::tensor({{{2.0f, 1.0f}, {0.0f, 0.0f}, {2.0f, 1.0f}},
                                     {{1.5f, 2.0f}, {9.0f, 1.0f}, {2.0f, 2.0f}}})
                          .requires_grad_(true);  // [P=2, B=3, 2]
  const torch::Tensor scene = torch::tensor({0, 0, 1}, torch::kLong);
  const torch::Tensor loss = OffWalkableLoss(abs, scene, density);
  // On the column: 1; half way to it: 0.5; away, outside the image, or in
  // a scene without a density: 0. Mean over the 6 points.
  EXPECT_NEAR(loss.item<double>(), (1.0 + 0.5) / 6, 1e-6);
  loss.backward();
  // Half way, the gradient in x points up the slope (towards the column):
  // descending it moves the point away.
  EXPECT_NEAR(abs.grad()[1][0][0].item<double>(), 1.0 / 6, 1e-6);
  EXPECT_NEAR(abs.grad()[1][0][1].item<double>(), 0.0, 1e-6);
  EXPECT_NEAR(abs.grad()[1][2][0].item<double>(), 0.0, 1e-6);  // scene 1
  // K samples [K, P, B, 2] are the same points as their concatenation.
  const torch::Tensor two = torch::stack({abs.detach(), abs.detach()});
  EXPECT_NEAR(OffWalkableLoss(two, scene, density).item<double>(),
              (1.0 + 0.5) / 6, 1e-6);
}

TEST(LossesTest, VarietyTakesMinimumPerWindow) {
  torch::manual_seed(15);
  const torch::Tensor sse =
      torch::tensor({0, 2, 2, 3}, torch::kLong).view({2, 2});
  const torch::Tensor gt = torch::randn({8, 3, 2});
  const torch::Tensor scale = torch::ones({3});
  const torch::Tensor pred1 = gt + torch::randn_like(gt);
  EXPECT_NEAR(VarietyL2Loss(pred1.unsqueeze(0), gt, scale, sse).item<double>(),
              TrajectoryL2Loss(pred1, gt, scale).item<double>(), 1e-5);
  // Sample 0 perfect for window 0, sample 1 perfect for window 1.
  torch::Tensor k = torch::stack({gt.clone(), gt.clone()});
  k[0].select(1, 2) += 1;  // window 1 wrong in sample 0
  k[1].select(1, 0) += 1;  // window 0 wrong in sample 1
  EXPECT_NEAR(VarietyL2Loss(k, gt, scale, sse).item<double>(), 0.0, 1e-6);
  // Per window: the min is joint over the window's agents.
  torch::Tensor j = torch::stack({gt.clone(), gt.clone()});
  j[0].select(1, 0) += 1;  // agent 0 wrong in sample 0
  j[1].select(1, 1) += 1;  // agent 1 wrong in sample 1
  EXPECT_NEAR(VarietyL2Loss(j, gt, scale, sse).item<double>(), 16.0 / 3, 1e-5);
  EXPECT_NEAR(VarietyL2Loss(j, gt, scale, sse, true, /*per_window=*/false)
                  .item<double>(),
              0.0, 1e-6);
  // mean_weight adds the mean over samples and agents of the per-agent
  // errors: (16 + 0 + 0 + 0 + 16 + 0) / 6 = 16 / 3, so 16/3 + 0.5 * 16/3.
  EXPECT_NEAR(VarietyL2Loss(j, gt, scale, sse, true, true, false, 0.5)
                  .item<double>(),
              8.0, 1e-5);
  EXPECT_NEAR(VarietyL2Loss(j, gt, scale, sse, true, false, false, 0.5)
                  .item<double>(),
              8.0 / 3, 1e-5);
}

TEST(LossesTest, TotalGeneratorLossFollowsFlags) {
  AuxLosses aux{torch::tensor(2.f), torch::tensor(3.f), torch::tensor(4.f)};
  const torch::Tensor score = torch::tensor(5.f), traj = torch::tensor(6.f);
  ModelConfig c;
  EXPECT_NEAR(TotalGeneratorLoss(c, aux, score, traj).total.item<double>(),
              0.05 * 2 + 0.05 * 3 + 0.5 * 4 + 5 + 0.1 * 6, 1e-6);
  c.use_labels = false;
  GeneratorLossTerms t = TotalGeneratorLoss(c, aux, score, traj);
  EXPECT_EQ(t.labels.item<float>(), 0.f);
  EXPECT_NEAR(t.total.item<double>(), 0.05 * 2 + 0.5 * 4 + 5 + 0.1 * 6, 1e-6);
  c.use_maps = false;
  t = TotalGeneratorLoss(c, AuxLosses{}, score, traj);
  EXPECT_NEAR(t.total.item<double>(), 5 + 0.1 * 6, 1e-6);
}

TEST(RelativeToAbsoluteTest, CumulativeSum) {
  const torch::Tensor rel =
      torch::tensor({1.f, 2.f, 3.f, 4.f, 5.f, 6.f}).view({3, 1, 2});
  const torch::Tensor abs =
      RelativeToAbsolute(rel, torch::tensor({{10.f, 20.f}}));
  EXPECT_TRUE(torch::equal(
      abs,
      torch::tensor({11.f, 22.f, 14.f, 26.f, 19.f, 32.f}).view({3, 1, 2})));
  // K samples [K, T, B, 2]: each sample on its own.
  const torch::Tensor k = RelativeToAbsolute(torch::stack({rel, -rel}),
                                             torch::tensor({{10.f, 20.f}}));
  EXPECT_TRUE(torch::equal(k[0], abs));
  EXPECT_TRUE(torch::equal(
      k[1], torch::tensor({9.f, 18.f, 6.f, 14.f, 1.f, 8.f}).view({3, 1, 2})));
}

TEST(ValidateBatchTest, NamesTheBadField) {
  TrajectoryBatch b = MakeBatch({2, 1}, 10, 8);
  EXPECT_TRUE(ValidateBatch(b, 10, 8, true, 2).ok());
  TrajectoryBatch bad = b;
  bad.scale = torch::ones({2});
  EXPECT_NE(ValidateBatch(bad, 10, 8, true).message().find("scale"),
            std::string::npos);
  bad = b;
  bad.seq_start_end = torch::tensor({0, 1, 2, 3}, torch::kLong).view({2, 2});
  EXPECT_NE(ValidateBatch(bad, 10, 8, true).message().find("seq_start_end"),
            std::string::npos);
  bad = b;
  bad.scene = torch::tensor({0, 0, 5}, torch::kLong);
  EXPECT_NE(ValidateBatch(bad, 10, 8, true, 2).message().find("scene"),
            std::string::npos);
  bad = b;
  bad.pred_rel = torch::Tensor();
  EXPECT_FALSE(ValidateBatch(bad, 10, 8, true).ok());
  EXPECT_TRUE(
      ValidateBatch(bad, 10, 8, false).ok());  // inference: future optional
}

}  // namespace
}  // namespace dcm::predictor
