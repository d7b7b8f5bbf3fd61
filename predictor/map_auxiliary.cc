#include "predictor/map_auxiliary.h"

#include <utility>

namespace dcm::predictor {
namespace {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

// ResNet's BasicBlock: two 3x3 convs with BN, identity (or 1x1/stride conv +
// BN) shortcut, ReLU after the sum.
class BasicBlockImpl : public nn::Module {
 public:
  BasicBlockImpl(int64_t in, int64_t out, int64_t stride) {
    conv1_ = register_module("conv1", nn::Conv2d(nn::Conv2dOptions(in, out, 3)
                                                     .stride(stride)
                                                     .padding(1)
                                                     .bias(false)));
    bn1_ = register_module("bn1", nn::BatchNorm2d(out));
    conv2_ = register_module(
        "conv2",
        nn::Conv2d(nn::Conv2dOptions(out, out, 3).padding(1).bias(false)));
    bn2_ = register_module("bn2", nn::BatchNorm2d(out));
    if (stride != 1 || in != out) {
      downsample_ = register_module(
          "downsample",
          nn::Sequential(
              nn::Conv2d(
                  nn::Conv2dOptions(in, out, 1).stride(stride).bias(false)),
              nn::BatchNorm2d(out)));
    }
  }
  torch::Tensor forward(const torch::Tensor& x) {
    torch::Tensor y = torch::relu(bn1_(conv1_(x)));
    y = bn2_(conv2_(y));
    return torch::relu(y + (downsample_ ? downsample_->forward(x) : x));
  }

 private:
  nn::Conv2d conv1_{nullptr}, conv2_{nullptr};
  nn::BatchNorm2d bn1_{nullptr}, bn2_{nullptr};
  nn::Sequential downsample_{nullptr};
};
TORCH_MODULE(BasicBlock);

torch::Tensor Zero() { return torch::zeros({}); }

}  // namespace

// ---------------------------------------------------------------------------
MapDecoderRImpl::MapDecoderRImpl(int64_t map_features) {
  net_ = register_module(
      "net",
      nn::Sequential(nn::Conv2d(nn::Conv2dOptions(map_features, 5, 1)),
                     nn::ReLU(), nn::Conv2d(nn::Conv2dOptions(5, 3, 1))));
  // Zero biases: a random bias would dominate the small initial map values.
  torch::NoGradGuard no_grad;
  for (const auto& m : net_->modules(false)) {
    if (auto* conv = m->as<nn::Conv2d>()) nn::init::zeros_(conv->bias);
  }
}

torch::Tensor MapDecoderRImpl::forward(const torch::Tensor& map) {
  return net_->forward(map);
}

// ---------------------------------------------------------------------------
MapEncoderRImpl::MapEncoderRImpl(MapEncoderROptions options) {
  const int64_t w = options.base_width;
  nn::Sequential backbone(
      nn::Conv2d(nn::Conv2dOptions(3, w, 7).stride(2).padding(3).bias(false)),
      nn::BatchNorm2d(w), nn::ReLU(),
      nn::MaxPool2d(nn::MaxPool2dOptions(3).stride(2).padding(1)));
  int64_t in = w;
  for (int stage = 0; stage < 4; ++stage) {
    const int64_t out = w << stage;
    backbone->push_back(BasicBlock(in, out, stage == 0 ? 1 : 2));
    backbone->push_back(BasicBlock(out, out, 1));
    in = out;
  }
  backbone_ = register_module("backbone", backbone);
  head_ = register_module(
      "head",
      nn::Sequential(
          nn::Conv2d(nn::Conv2dOptions(in, 10, 1)), nn::ReLU(),
          nn::Conv2d(nn::Conv2dOptions(10, 10, 3).padding(1)), nn::ReLU(),
          nn::Conv2d(
              nn::Conv2dOptions(10, options.map_features, 3).padding(1))));
  // torchvision's ResNet init for the backbone.
  torch::NoGradGuard no_grad;
  for (const auto& m : backbone_->modules(/*include_self=*/false)) {
    if (auto* conv = m->as<nn::Conv2d>()) {
      nn::init::kaiming_normal_(conv->weight, 0.0, torch::kFanOut,
                                torch::kReLU);
    } else if (auto* bn = m->as<nn::BatchNorm2d>()) {
      nn::init::ones_(bn->weight);
      nn::init::zeros_(bn->bias);
    }
  }
}

torch::Tensor MapEncoderRImpl::forward(const torch::Tensor& image) {
  TORCH_CHECK(image.dim() == 4 && image.size(1) == 3,
              "MapEncoderR: image must be [N, 3, h, w]");
  const torch::Tensor low =
      head_->forward(backbone_->forward(image * 2.0 - 1.0));
  return F::interpolate(
      low, F::InterpolateFuncOptions()
               .size(std::vector<int64_t>{image.size(2), image.size(3)})
               .mode(torch::kBilinear)
               .align_corners(false));
}

// ---------------------------------------------------------------------------
MapDecoderSImpl::MapDecoderSImpl(int64_t map_features) {
  net_ = register_module(
      "net",
      nn::Sequential(nn::Conv2d(nn::Conv2dOptions(map_features, 5, 5)),
                     nn::ReLU(), nn::Conv2d(nn::Conv2dOptions(5, 5, 5)),
                     nn::ReLU(), nn::Conv2d(nn::Conv2dOptions(5, 2, 1))));
}

torch::Tensor MapDecoderSImpl::forward(const torch::Tensor& map) {
  return net_->forward(map);
}

torch::Tensor DecodeLabelScores(MapDecoderSImpl& decoder,
                                const torch::Tensor& map) {
  TORCH_CHECK(map.dim() == 3, "DecodeLabelScores: map must be [F, H, W]");
  const int64_t halo = kMapDecoderSHalo;
  const torch::Tensor padded =
      torch::constant_pad_nd(map.unsqueeze(0), {halo, halo, halo, halo}, 0);
  return decoder.forward(padded)[0].contiguous();
}

GroundImage DecodeWalkableGround(MapDecoderSImpl& decoder,
                                 const torch::Tensor& map) {
  const torch::Tensor off =
      DecodeLabelScores(decoder, map)[0].lt(0).to(torch::kUInt8).contiguous();
  GroundImage ground;
  ground.height = static_cast<int>(off.size(0));
  ground.width = static_cast<int>(off.size(1));
  ground.off.assign(off.data_ptr<uint8_t>(),
                    off.data_ptr<uint8_t>() + off.numel());
  return ground;
}

// ---------------------------------------------------------------------------
torch::Tensor SparsityLoss(const torch::Tensor& patches, double epsilon) {
  TORCH_CHECK(patches.dim() == 4, "SparsityLoss: patches must be [N, F, h, w]");
  if (patches.numel() == 0) return Zero();
  const int64_t h = patches.size(2), w = patches.size(3);
  // Kernel 1 at (r, c): eps * (M[r, c-1] - M[r, c]); kernel 2: eps * (M[r-1, c]
  // - M[r, c]).
  const torch::Tensor dx = patches.slice(3, 0, w - 1) - patches.slice(3, 1, w);
  const torch::Tensor dy = patches.slice(2, 0, h - 1) - patches.slice(2, 1, h);
  return std::abs(epsilon) * (dx.abs().sum() + dy.abs().sum()) /
         static_cast<double>(patches.numel());
}

torch::Tensor LabelLoss(const torch::Tensor& decoded,
                        const torch::Tensor& labels) {
  TORCH_CHECK(decoded.sizes() == labels.sizes(),
              "LabelLoss: decoded and labels differ in shape");
  const torch::Tensor mask = (labels != 0).to(decoded.scalar_type());
  const torch::Tensor diff = labels - mask * decoded;
  return diff.pow(2).sum() / mask.sum().clamp_min(1.0);
}

torch::Tensor SampleAuxCorners(int64_t height, int64_t width, int64_t size,
                               int64_t count, at::Generator generator) {
  const int64_t max_x = std::max<int64_t>(width - size, 0);
  const int64_t max_y = std::max<int64_t>(height - size, 0);
  const torch::Tensor x =
      torch::randint(max_x + 1, {count}, generator, torch::kLong);
  const torch::Tensor y =
      torch::randint(max_y + 1, {count}, generator, torch::kLong);
  return torch::stack({x, y}, 1);
}

// ---------------------------------------------------------------------------
MapAuxiliaryImpl::MapAuxiliaryImpl(const ModelConfig& config)
    : config_(config) {
  decoder_r_ = register_module("decoder_r", MapDecoderR(config_.map_features));
  encoder_r_ = register_module(
      "encoder_r",
      MapEncoderR(MapEncoderROptions{.map_features = config_.map_features,
                                     .base_width = config_.resnet_base_width}));
  decoder_s_ = register_module("decoder_s", MapDecoderS(config_.map_features));
}

AuxLosses MapAuxiliaryImpl::forward(ContextMapsImpl& maps,
                                    const std::vector<SceneAuxInputs>& scenes) {
  const int64_t a = config_.aux_patch_size;
  std::vector<torch::Tensor> map_patches, image_patches, halo_patches,
      label_patches;
  for (const SceneAuxInputs& s : scenes) {
    TORCH_CHECK(s.scene >= 0 && s.scene < maps.num_scenes(),
                "MapAuxiliary: scene ", s.scene, " out of range");
    const torch::Tensor& map = maps.map(s.scene);
    TORCH_CHECK(s.image.dim() == 3 && s.image.size(0) == 3 &&
                    s.image.size(1) == map.size(1) &&
                    s.image.size(2) == map.size(2),
                "MapAuxiliary: image of scene ", s.scene, " must be [3, ",
                map.size(1), ", ", map.size(2), "]");
    TORCH_CHECK(s.corners.dim() == 2 && s.corners.size(1) == 2,
                "MapAuxiliary: corners must be [N, 2]");
    if (s.corners.size(0) == 0) continue;
    map_patches.push_back(CropPatches(map, s.corners, a));
    image_patches.push_back(
        CropPatches(s.image.to(torch::kFloat), s.corners, a));
    if (config_.use_labels && s.labels.defined()) {
      TORCH_CHECK(s.labels.dim() == 3 && s.labels.size(0) == 2 &&
                      s.labels.size(1) == map.size(1) &&
                      s.labels.size(2) == map.size(2),
                  "MapAuxiliary: labels of scene ", s.scene, " must be [2, ",
                  map.size(1), ", ", map.size(2), "]");
      halo_patches.push_back(CropPatches(map, s.corners - kMapDecoderSHalo,
                                         a + 2 * kMapDecoderSHalo));
      label_patches.push_back(
          CropPatches(s.labels.to(torch::kFloat), s.corners, a));
    }
  }
  AuxLosses out{Zero(), Zero(), Zero()};
  if (map_patches.empty()) return out;
  const torch::Tensor m = torch::cat(map_patches);      // [N, F, a, a]
  const torch::Tensor img = torch::cat(image_patches);  // [N, 3, a, a]
  out.image =
      torch::mse_loss(decoder_r_(m), img) + torch::mse_loss(m, encoder_r_(img));
  out.sparsity = SparsityLoss(m, config_.sparsity_epsilon);
  if (!halo_patches.empty()) {
    out.labels = LabelLoss(decoder_s_(torch::cat(halo_patches)),
                           torch::cat(label_patches));
  }
  return out;
}

}  // namespace dcm::predictor
