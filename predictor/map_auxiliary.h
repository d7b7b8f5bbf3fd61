// The auxiliary map losses of the paper (III.C-E): image explanation
// (MapDecoder_R, MapEncoder_R), semantic label reconstruction (MapDecoder_S)
// and the sparsity prior, all on randomly selected patches of each map.
//
// Shapes: F = map_features, a = aux_patch_size, N = patches of one scene.
#ifndef DCM_PREDICTOR_MAP_AUXILIARY_H_
#define DCM_PREDICTOR_MAP_AUXILIARY_H_

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "predictor/context_maps.h"
#include "predictor/model_config.h"
#include "predictor/sample_selection.h"

namespace dcm::predictor {

// MapDecoder_R: map -> reference image, pixelwise. 1x1 conv F->5 + ReLU
// (the paper's "single 5-feature pixelwise operator"), then a linear 1x1
// conv 5->3. [N, F, h, w] -> [N, 3, h, w] (target: image in [0, 1]).
class MapDecoderRImpl : public torch::nn::Module {
 public:
  explicit MapDecoderRImpl(int64_t map_features);
  torch::Tensor forward(const torch::Tensor& map);

 private:
  torch::nn::Sequential net_{nullptr};
};
TORCH_MODULE(MapDecoderR);

struct MapEncoderROptions {
  int64_t map_features = 2;
  // Width of the stem; the four stages have 1x, 2x, 4x, 8x this (64 =
  // ResNet18).
  int64_t base_width = 64;
};

// MapEncoder_R: image -> map features. The convolutional layers of ResNet18
// (7x7/2 conv, BN, ReLU, 3x3/2 max-pool, 4 stages of 2 BasicBlocks, strides
// 1,2,2,2; random init: no pretrained weights offline), then the paper's head:
// conv 1x1 -> 10, ReLU, conv 3x3 -> 10, ReLU, conv 3x3 -> F (linear), then
// bilinear upsampling (align_corners = false) back to the input's size.
// Input is the image mapped to [-1, 1] (2 I - 1, done here).
// [N, 3, h, w] in [0, 1] -> [N, F, h, w]. BatchNorm: call train()/eval().
class MapEncoderRImpl : public torch::nn::Module {
 public:
  explicit MapEncoderRImpl(MapEncoderROptions options);
  torch::Tensor forward(const torch::Tensor& image);

 private:
  torch::nn::Sequential backbone_{nullptr};
  torch::nn::Sequential head_{nullptr};
};
TORCH_MODULE(MapEncoderR);

// MapDecoder_S: map -> label scores for {walkable, obstacle}. Two 5x5 ReLU
// convs with 5 features each, then a linear 1x1 conv 5->2. Unpadded
// ("valid"): [N, F, h + 8, w + 8] -> [N, 2, h, w]; callers crop a halo of
// kMapDecoderSHalo pixels around the region they want decoded.
inline constexpr int64_t kMapDecoderSHalo = 4;
class MapDecoderSImpl : public torch::nn::Module {
 public:
  explicit MapDecoderSImpl(int64_t map_features);
  torch::Tensor forward(const torch::Tensor& map);

 private:
  torch::nn::Sequential net_{nullptr};
};
TORCH_MODULE(MapDecoderS);

// MapDecoder_S's label scores over a whole [F, H, W] map, zero-padded by
// kMapDecoderSHalo: [2, H, W] (channel 0 walkable, 1 obstacle; L_labels
// trains them towards +1 where a label says yes, -1 where it says no).
// Throws c10::Error on a bad shape.
torch::Tensor DecodeLabelScores(MapDecoderSImpl& decoder,
                                const torch::Tensor& map);

// Where DecodeLabelScores's walkable score of `map` is negative: the ground
// predictor::SelectOnGround keeps samples off. Throws as DecodeLabelScores.
GroundImage DecodeWalkableGround(MapDecoderSImpl& decoder,
                                 const torch::Tensor& map);

// L_sparsity on patches [N, F, h, w]: the map convolved (per channel) with
// the paper's kernels, D_x = eps (M[r, c-1] - M[r, c]) and
// D_y = eps (M[r-1, c] - M[r, c]), evaluated where both pixels lie inside the
// patch; returns (sum |D_x| + sum |D_y|) / (N F h w) (the L1 norm per map
// element, so the weight does not depend on the patch count or size).
torch::Tensor SparsityLoss(const torch::Tensor& patches, double epsilon);

// L_labels on decoded scores [N, T, h, w] and labels [N, T, h, w] in
// {1, -1, 0}: sum over types and pixels of (L - B o D)^2 with B = |L|,
// divided by max(1, sum B) (mean over labelled pixels). Unlabelled pixels
// contribute nothing (value and gradient).
torch::Tensor LabelLoss(const torch::Tensor& decoded,
                        const torch::Tensor& labels);

// The auxiliary inputs of one scene.
struct SceneAuxInputs {
  // Index into the ContextMaps.
  int64_t scene = 0;
  // [3, H, W] float32 reference image, RGB in [0, 1], same H, W as the map.
  torch::Tensor image;
  // [2, H, W] float32 labels in {1, -1, 0} (channel 0 walkable, 1 obstacle).
  // Undefined: the scene has no labels (contributes nothing to L_labels).
  torch::Tensor labels;
  // [N, 2] int64 top-left corners (x = column, y = row) of the aux patches;
  // from SampleAuxCorners, or explicit.
  torch::Tensor corners;
};

// Draws `count` corners uniformly so each size-`size` patch lies inside an
// H x W map (corner 0 on an axis shorter than size; the rest zero-padded).
// Returns [count, 2] int64. Reproducible through `generator`.
torch::Tensor SampleAuxCorners(int64_t height, int64_t width, int64_t size,
                               int64_t count, at::Generator generator);

// The three auxiliary losses as scalar tensors (0 when a term has no input).
struct AuxLosses {
  torch::Tensor image;     // L_image
  torch::Tensor labels;    // L_labels
  torch::Tensor sparsity;  // L_sparsity
};

// Holds MapDecoder_R, MapEncoder_R and MapDecoder_S (options: ModelConfig).
class MapAuxiliaryImpl : public torch::nn::Module {
 public:
  explicit MapAuxiliaryImpl(const ModelConfig& config);

  // Computes the losses over the scenes' aux patches (side aux_patch_size):
  //   L_image = mean_sq(I - MapDecoder_R(M)) + mean_sq(M - MapEncoder_R(I)),
  //   L_labels = LabelLoss(MapDecoder_S(M with a 4-pixel halo), L),
  //   L_sparsity = SparsityLoss(M, sparsity_epsilon),
  // each pooled over all patches of all scenes (means over elements, so
  // scenes count by their number of patches). Gradients reach the maps only
  // at the patch pixels (plus the halo for L_labels). Throws c10::Error on
  // shape mismatches.
  AuxLosses forward(ContextMapsImpl& maps,
                    const std::vector<SceneAuxInputs>& scenes);

  MapDecoderR decoder_r() const { return decoder_r_; }
  MapEncoderR encoder_r() const { return encoder_r_; }
  MapDecoderS decoder_s() const { return decoder_s_; }

 private:
  ModelConfig config_;
  MapDecoderR decoder_r_{nullptr};
  MapEncoderR encoder_r_{nullptr};
  MapDecoderS decoder_s_{nullptr};
};
TORCH_MODULE(MapAuxiliary);

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_MAP_AUXILIARY_H_
