#include "predictor/context_maps.h"

#include <algorithm>
#include <cstring>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"

namespace dcm::predictor {
namespace {

std::string ShapeString(const torch::Tensor& t) {
  if (!t.defined()) return "undefined";
  std::string s = "[";
  for (int64_t d = 0; d < t.dim(); ++d) {
    absl::StrAppend(&s, d == 0 ? "" : ", ", t.size(d));
  }
  return s + "]";
}

absl::Status CheckTensor(const char* name, const torch::Tensor& t,
                         std::vector<int64_t> shape, torch::ScalarType dtype) {
  if (!t.defined())
    return absl::InvalidArgumentError(
        absl::StrCat("batch.", name, " is undefined"));
  bool ok = t.dim() == static_cast<int64_t>(shape.size());
  for (size_t d = 0; ok && d < shape.size(); ++d) {
    if (shape[d] >= 0 && t.size(d) != shape[d]) ok = false;
  }
  if (!ok) {
    std::string want = "[";
    for (size_t d = 0; d < shape.size(); ++d) {
      absl::StrAppend(
          &want, d == 0 ? "" : ", ",
          shape[d] < 0 ? std::string("*") : std::to_string(shape[d]));
    }
    return absl::InvalidArgumentError(
        absl::StrCat("batch.", name, " has shape ", ShapeString(t),
                     ", expected ", want, "]"));
  }
  if (t.scalar_type() != dtype) {
    return absl::InvalidArgumentError(absl::StrCat(
        "batch.", name, " has dtype ", c10::toString(t.scalar_type()),
        ", expected ", c10::toString(dtype)));
  }
  if (!t.device().is_cpu()) {
    return absl::InvalidArgumentError(
        absl::StrCat("batch.", name, " is not on the CPU"));
  }
  if (t.is_floating_point() && t.numel() > 0 &&
      !torch::isfinite(t).all().item<bool>()) {
    return absl::InvalidArgumentError(
        absl::StrCat("batch.", name, " has non-finite values"));
  }
  return absl::OkStatus();
}

// CropPatches for a float map without autograd: row copies (strided reads
// for stride > 1), zeros outside the image (the same values as the gather
// path).
torch::Tensor CropPatchesNoGrad(const torch::Tensor& map,
                                const torch::Tensor& top_left, int64_t size,
                                int64_t stride) {
  const int64_t c = map.size(0), h = map.size(1), w = map.size(2);
  const int64_t n = top_left.size(0);
  const torch::Tensor src = map.contiguous();
  const torch::Tensor tl = top_left.to(torch::kLong).contiguous();
  torch::Tensor out = torch::empty({n, c, size, size}, src.options());
  const float* m = src.data_ptr<float>();
  const int64_t* corner = tl.data_ptr<int64_t>();
  float* o = out.data_ptr<float>();
  for (int64_t i = 0; i < n; ++i) {
    const int64_t x0 = corner[2 * i], y0 = corner[2 * i + 1];
    // Patch columns [lo, hi) are inside the image: 0 <= x0 + k * stride < w.
    // (-x0 + stride - 1) / stride rounds up for -x0 > 0; the clamps cover
    // the rest (x0 >= 0, or the patch entirely left or right of the image).
    const int64_t lo =
        x0 >= 0 ? 0 : std::clamp<int64_t>((-x0 + stride - 1) / stride, 0, size);
    const int64_t hi =
        x0 >= w ? lo
                : std::clamp<int64_t>((w - x0 + stride - 1) / stride, lo, size);
    for (int64_t ch = 0; ch < c; ++ch) {
      for (int64_t r = 0; r < size; ++r) {
        float* dst = o + ((i * c + ch) * size + r) * size;
        const int64_t y = y0 + r * stride;
        if (y < 0 || y >= h || lo == hi) {
          std::fill(dst, dst + size, 0.0f);
          continue;
        }
        std::fill(dst, dst + lo, 0.0f);
        const int64_t row = (ch * h + y) * w + x0;
        if (stride == 1) {
          std::memcpy(dst + lo, m + row + lo, sizeof(float) * (hi - lo));
        } else {
          for (int64_t k = lo; k < hi; ++k) dst[k] = m[row + k * stride];
        }
        std::fill(dst + hi, dst + size, 0.0f);
      }
    }
  }
  return out;
}

}  // namespace

absl::Status ValidateBatch(const TrajectoryBatch& b, int obs_len, int pred_len,
                           bool require_future, int64_t num_scenes) {
  try {
    if (!b.obs_abs.defined() || b.obs_abs.dim() != 3) {
      return absl::InvalidArgumentError(
          absl::StrCat("batch.obs_abs has shape ", ShapeString(b.obs_abs),
                       ", expected [", obs_len, ", B, 2]"));
    }
    const int64_t n = b.obs_abs.size(1);
    if (n < 1) return absl::InvalidArgumentError("batch has no agents");
    absl::Status s;
    if (!(s = CheckTensor("obs_abs", b.obs_abs, {obs_len, n, 2}, torch::kFloat))
             .ok())
      return s;
    if (!(s = CheckTensor("obs_rel", b.obs_rel, {obs_len, n, 2}, torch::kFloat))
             .ok())
      return s;
    if (require_future || b.pred_abs.defined()) {
      if (!(s = CheckTensor("pred_abs", b.pred_abs, {pred_len, n, 2},
                            torch::kFloat))
               .ok())
        return s;
    }
    if (require_future || b.pred_rel.defined()) {
      if (!(s = CheckTensor("pred_rel", b.pred_rel, {pred_len, n, 2},
                            torch::kFloat))
               .ok())
        return s;
    }
    if (!(s = CheckTensor("scene", b.scene, {n}, torch::kLong)).ok()) return s;
    if (!(s = CheckTensor("scale", b.scale, {n}, torch::kFloat)).ok()) return s;
    if (!(b.scale > 0).all().item<bool>()) {
      return absl::InvalidArgumentError("batch.scale must be > 0");
    }
    if (b.patch_offset.defined() &&
        !(s = CheckTensor("patch_offset", b.patch_offset, {obs_len, n, 2},
                          torch::kFloat))
             .ok())
      return s;
    if (num_scenes >= 0) {
      if (b.scene.min().item<int64_t>() < 0 ||
          b.scene.max().item<int64_t>() >= num_scenes) {
        return absl::InvalidArgumentError(
            absl::StrCat("batch.scene out of range [0, ", num_scenes, ")"));
      }
    }
    if (!(s = CheckTensor("seq_start_end", b.seq_start_end, {-1, 2},
                          torch::kLong))
             .ok())
      return s;
    const int64_t windows = b.seq_start_end.size(0);
    if (windows < 1)
      return absl::InvalidArgumentError("batch.seq_start_end is empty");
    auto se = b.seq_start_end.accessor<int64_t, 2>();
    int64_t expect = 0;
    for (int64_t w = 0; w < windows; ++w) {
      if (se[w][0] != expect || se[w][1] <= se[w][0]) {
        return absl::InvalidArgumentError(absl::StrCat(
            "batch.seq_start_end row ", w, " is [", se[w][0], ", ", se[w][1],
            "): windows must be non-empty, contiguous and in order from 0"));
      }
      expect = se[w][1];
    }
    if (expect != n) {
      return absl::InvalidArgumentError(absl::StrCat(
          "batch.seq_start_end ends at ", expect, ", expected B = ", n));
    }
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("batch: ", e.what_without_backtrace()));
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("batch: ", e.what()));
  }
  return absl::OkStatus();
}

torch::Tensor CropPatches(const torch::Tensor& map,
                          const torch::Tensor& top_left, int64_t size,
                          int64_t stride) {
  TORCH_CHECK(map.dim() == 3, "CropPatches: map must be [C, H, W]");
  TORCH_CHECK(top_left.dim() == 2 && top_left.size(1) == 2,
              "CropPatches: top_left must be [N, 2]");
  TORCH_CHECK(size > 0, "CropPatches: size must be > 0");
  TORCH_CHECK(stride > 0, "CropPatches: stride must be > 0");
  const int64_t c = map.size(0), h = map.size(1), w = map.size(2);
  const int64_t n = top_left.size(0);
  if (map.scalar_type() == torch::kFloat &&
      !(torch::GradMode::is_enabled() && map.requires_grad())) {
    return CropPatchesNoGrad(map, top_left, size, stride);
  }
  const auto long_opts = torch::TensorOptions().dtype(torch::kLong);
  const torch::Tensor tl = top_left.to(torch::kLong);
  const torch::Tensor ar = torch::arange(size, long_opts) * stride;
  const torch::Tensor rows = tl.select(1, 1).unsqueeze(1) + ar;  // [N, s]
  const torch::Tensor cols = tl.select(1, 0).unsqueeze(1) + ar;  // [N, s]
  const torch::Tensor valid =
      ((rows >= 0) & (rows < h)).unsqueeze(2) &
      ((cols >= 0) & (cols < w)).unsqueeze(1);  // [N, s, s]
  const torch::Tensor flat =
      rows.clamp(0, h - 1).unsqueeze(2) * w + cols.clamp(0, w - 1).unsqueeze(1);
  torch::Tensor gathered =
      map.reshape({c, h * w}).index_select(1, flat.reshape({-1}));
  gathered = gathered.view({c, n, size, size}).permute({1, 0, 2, 3});
  return (gathered * valid.unsqueeze(1).to(map.scalar_type())).contiguous();
}

torch::Tensor PatchCorners(const torch::Tensor& centres, int64_t patch_size,
                           int64_t stride) {
  TORCH_CHECK(centres.dim() == 2 && centres.size(1) == 2,
              "PatchCorners: centres must be [N, 2]");
  TORCH_CHECK(stride > 0, "PatchCorners: stride must be > 0");
  // Clamp first so non-finite or absurd positions cannot overflow int64; such
  // patches are simply all padding.
  torch::Tensor c =
      torch::nan_to_num(centres.to(torch::kDouble), 0.0).clamp(-1e7, 1e7);
  return torch::floor(c + 0.5).to(torch::kLong) - (patch_size / 2) * stride;
}

torch::Tensor PatchSelection(const torch::Tensor& map,
                             const torch::Tensor& centres, int64_t patch_size,
                             int64_t stride) {
  return CropPatches(map, PatchCorners(centres, patch_size, stride),
                     patch_size, stride);
}

ContextMapsImpl::ContextMapsImpl(ContextMapsOptions options)
    : options_(options) {
  TORCH_CHECK(options_.features > 0, "ContextMaps: features must be > 0");
}

int64_t ContextMapsImpl::AddScene(int64_t height, int64_t width) {
  TORCH_CHECK(height > 0 && width > 0,
              "ContextMaps::AddScene: size must be positive");
  const int64_t index = num_scenes();
  torch::Tensor m;
  {
    torch::NoGradGuard no_grad;
    m = torch::randn({options_.features, height, width}) * options_.init_std;
  }
  maps_.push_back(register_parameter("map_" + std::to_string(index), m));
  return index;
}

int64_t ContextMapsImpl::AddMap(torch::Tensor map) {
  TORCH_CHECK(map.dim() == 3 && map.size(0) == options_.features &&
                  map.size(1) > 0 && map.size(2) > 0 &&
                  map.scalar_type() == torch::kFloat,
              "ContextMaps::AddMap: expected a float32 [", options_.features,
              ", H, W] map, got ", map.sizes(), " ", map.scalar_type());
  const int64_t index = num_scenes();
  maps_.push_back(std::move(map));
  return index;
}

torch::Tensor ContextMapsImpl::Select(const torch::Tensor& scene,
                                      const torch::Tensor& centres,
                                      int64_t patch_size, bool detach,
                                      int64_t stride) const {
  TORCH_CHECK(scene.dim() == 1 && centres.dim() == 2 &&
                  centres.size(0) == scene.size(0),
              "ContextMaps::Select: scene [N] and centres [N, 2] expected");
  TORCH_CHECK(num_scenes() > 0, "ContextMaps::Select: no scenes");
  auto get = [&](int64_t s) -> torch::Tensor {
    TORCH_CHECK(s >= 0 && s < num_scenes(), "ContextMaps::Select: scene index ",
                s, " out of range [0, ", num_scenes(), ")");
    return detach ? maps_[s].detach() : maps_[s];
  };
  const torch::Tensor corners = PatchCorners(centres, patch_size, stride);
  const torch::Tensor scene_l = scene.to(torch::kLong);
  if (scene_l.numel() == 0) {
    return torch::zeros({0, options_.features, patch_size, patch_size});
  }
  const torch::Tensor unique =
      std::get<0>(at::_unique(scene_l, /*sorted=*/true));
  if (unique.numel() == 1) {
    return CropPatches(get(unique.item<int64_t>()), corners, patch_size,
                       stride);
  }
  std::vector<torch::Tensor> pieces, order;
  auto u = unique.accessor<int64_t, 1>();
  for (int64_t k = 0; k < unique.numel(); ++k) {
    const torch::Tensor idx = (scene_l == u[k]).nonzero().squeeze(1);
    pieces.push_back(
        CropPatches(get(u[k]), corners.index_select(0, idx), patch_size,
                    stride));
    order.push_back(idx);
  }
  const torch::Tensor perm = torch::cat(order);
  const torch::Tensor inverse = torch::empty_like(perm);
  inverse.index_put_({perm}, torch::arange(perm.numel(), perm.options()));
  return torch::cat(pieces).index_select(0, inverse);
}

}  // namespace dcm::predictor
