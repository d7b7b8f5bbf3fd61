#include "predictor/model_config.h"

#include <cmath>
#include <functional>
#include <map>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace dcm::predictor {
namespace {

// X-macro of every scalar field: X(name, kind) with kind int / double / bool.
#define DCM_MODEL_CONFIG_FIELDS(X) \
  X(obs_len, int)                  \
  X(pred_len, int)                 \
  X(embedding_dim, int)            \
  X(encoder_hidden, int)           \
  X(decoder_hidden, int)           \
  X(mlp_dim, int)                  \
  X(bottleneck_dim, int)           \
  X(pool_hidden, int)              \
  X(noise_dim, int)                \
  X(use_pooling, bool)             \
  X(disc_embedding_dim, int)       \
  X(disc_hidden, int)              \
  X(disc_mlp_dim, int)             \
  X(disc_pooling, bool)            \
  X(use_maps, bool)                \
  X(use_labels, bool)              \
  X(residual_decoder, bool)        \
  X(map_features, int)             \
  X(map_init_std, double)          \
  X(patch_size, int)               \
  X(patch_stride, int)             \
  X(decoder_map_read, bool)        \
  X(patch_jitter_px, double)       \
  X(map_predictor_grad, double)    \
  X(map_embedding_dim, int)        \
  X(aux_patch_size, int)           \
  X(aux_patches_per_scene, int)    \
  X(resnet_base_width, int)        \
  X(sparsity_epsilon, double)      \
  X(w_image, double)               \
  X(w_labels, double)              \
  X(w_sparsity, double)            \
  X(w_score, double)               \
  X(w_traj, double)                \
  X(traj_loss_in_pixels, bool)     \
  X(traj_loss_ade, bool)           \
  X(best_k, int)                   \
  X(variety_per_agent, bool)       \
  X(variety_mean_weight, double)   \
  X(mode_first_sample, bool)       \
  X(w_off_walkable, double)        \
  X(off_walkable_sigma_px, double) \
  X(off_walkable_random_only, bool) \
  X(d_real_label, double)          \
  X(d_fake_label, double)          \
  X(g_target_label, double)

const char* NoiseTypeName(NoiseType t) {
  return t == NoiseType::kGaussian ? "gaussian" : "uniform";
}
const char* NoiseMixName(NoiseMix m) {
  return m == NoiseMix::kGlobal ? "global" : "per_agent";
}

absl::Status Bad(const char* field, const std::string& what) {
  return absl::InvalidArgumentError(
      absl::StrCat("model config field '", field, "': ", what));
}

absl::Status ReadField(const nlohmann::json& v, const char* name, int* out) {
  if (!v.is_number_integer())
    return Bad(name, "expected an integer, got " + v.dump());
  const int64_t x = v.get<int64_t>();
  if (x < -(1LL << 31) || x >= (1LL << 31)) return Bad(name, "out of range");
  *out = static_cast<int>(x);
  return absl::OkStatus();
}
absl::Status ReadField(const nlohmann::json& v, const char* name, double* out) {
  if (!v.is_number()) return Bad(name, "expected a number, got " + v.dump());
  *out = v.get<double>();
  if (!std::isfinite(*out)) return Bad(name, "not finite");
  return absl::OkStatus();
}
absl::Status ReadField(const nlohmann::json& v, const char* name, bool* out) {
  if (!v.is_boolean()) return Bad(name, "expected true/false, got " + v.dump());
  *out = v.get<bool>();
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateModelConfig(const ModelConfig& c) {
  auto positive = [](const char* name, int v) -> absl::Status {
    if (v <= 0) return Bad(name, absl::StrCat("must be > 0, got ", v));
    return absl::OkStatus();
  };
#define DCM_CHECK_POSITIVE(f)           \
  do {                                  \
    absl::Status s = positive(#f, c.f); \
    if (!s.ok()) return s;              \
  } while (false)
  DCM_CHECK_POSITIVE(obs_len);
  DCM_CHECK_POSITIVE(pred_len);
  DCM_CHECK_POSITIVE(embedding_dim);
  DCM_CHECK_POSITIVE(encoder_hidden);
  DCM_CHECK_POSITIVE(decoder_hidden);
  DCM_CHECK_POSITIVE(mlp_dim);
  DCM_CHECK_POSITIVE(bottleneck_dim);
  DCM_CHECK_POSITIVE(pool_hidden);
  DCM_CHECK_POSITIVE(disc_embedding_dim);
  DCM_CHECK_POSITIVE(disc_hidden);
  DCM_CHECK_POSITIVE(disc_mlp_dim);
  DCM_CHECK_POSITIVE(map_features);
  DCM_CHECK_POSITIVE(patch_size);
  DCM_CHECK_POSITIVE(patch_stride);
  DCM_CHECK_POSITIVE(map_embedding_dim);
  DCM_CHECK_POSITIVE(aux_patches_per_scene);
  DCM_CHECK_POSITIVE(resnet_base_width);
  DCM_CHECK_POSITIVE(best_k);
#undef DCM_CHECK_POSITIVE
  if (c.obs_len < 2) return Bad("obs_len", "must be >= 2");
  if (c.noise_dim < 0) return Bad("noise_dim", "must be >= 0");
  if (c.noise_dim >= c.decoder_hidden) {
    return Bad("noise_dim",
               absl::StrCat("must be < decoder_hidden (", c.decoder_hidden,
                            "), got ", c.noise_dim));
  }
  if (c.aux_patch_size < 64) {
    return Bad(
        "aux_patch_size",
        absl::StrCat(
            "must be >= 64 (MapEncoder_R has stride 32 and BatchNorm needs "
            "more than one value per channel), got ",
            c.aux_patch_size));
  }
  if (!(c.map_init_std >= 0.0)) return Bad("map_init_std", "must be >= 0");
  if (!(c.patch_jitter_px >= 0.0))
    return Bad("patch_jitter_px", "must be >= 0");
  if (!(c.map_predictor_grad >= 0.0 && c.map_predictor_grad <= 1.0))
    return Bad("map_predictor_grad", "must be in [0, 1]");
  if (c.use_labels && !c.use_maps)
    return Bad("use_labels", "requires use_maps");
  if (!(c.off_walkable_sigma_px > 0.0 && c.off_walkable_sigma_px <= 50.0))
    return Bad("off_walkable_sigma_px", "must be in (0, 50]");
  struct W {
    const char* name;
    double v;
  };
  for (const W& w : {W{"w_image", c.w_image}, W{"w_labels", c.w_labels},
                     W{"w_sparsity", c.w_sparsity}, W{"w_score", c.w_score},
                     W{"w_traj", c.w_traj},
                     W{"variety_mean_weight", c.variety_mean_weight},
                     W{"w_off_walkable", c.w_off_walkable}}) {
    if (!(w.v >= 0.0) || !std::isfinite(w.v))
      return Bad(w.name, "must be finite and >= 0");
  }
  return absl::OkStatus();
}

nlohmann::json ModelConfigToJson(const ModelConfig& c) {
  nlohmann::json j = nlohmann::json::object();
#define DCM_WRITE(f, kind) j[#f] = c.f;
  DCM_MODEL_CONFIG_FIELDS(DCM_WRITE)
#undef DCM_WRITE
  j["noise_type"] = NoiseTypeName(c.noise_type);
  j["noise_mix"] = NoiseMixName(c.noise_mix);
  return j;
}

absl::StatusOr<ModelConfig> ModelConfigFromJson(const nlohmann::json& j) {
  if (!j.is_object()) {
    return absl::InvalidArgumentError(
        "model config: expected a JSON object, got " + j.dump());
  }
  ModelConfig c;
  // Configs written before the residual decoder existed meant SGAN's.
  if (!j.contains("residual_decoder")) c.residual_decoder = false;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    bool known = false;
#define DCM_READ(f, kind)                             \
  if (key == #f) {                                    \
    known = true;                                     \
    absl::Status s = ReadField(it.value(), #f, &c.f); \
    if (!s.ok()) return s;                            \
  }
    DCM_MODEL_CONFIG_FIELDS(DCM_READ)
#undef DCM_READ
    if (key == "noise_type") {
      known = true;
      const auto& v = it.value();
      if (v == "gaussian") {
        c.noise_type = NoiseType::kGaussian;
      } else if (v == "uniform") {
        c.noise_type = NoiseType::kUniform;
      } else {
        return Bad("noise_type",
                   "expected \"gaussian\" or \"uniform\", got " + v.dump());
      }
    } else if (key == "noise_mix") {
      known = true;
      const auto& v = it.value();
      if (v == "global") {
        c.noise_mix = NoiseMix::kGlobal;
      } else if (v == "per_agent") {
        c.noise_mix = NoiseMix::kPerAgent;
      } else {
        return Bad("noise_mix",
                   "expected \"global\" or \"per_agent\", got " + v.dump());
      }
    }
    if (!known) {
      return absl::InvalidArgumentError(
          absl::StrCat("model config: unknown field '", key, "'"));
    }
  }
  absl::Status s = ValidateModelConfig(c);
  if (!s.ok()) return s;
  return c;
}

absl::StatusOr<ModelConfig> ModelConfigForRow(absl::string_view row) {
  ModelConfig c;
  // "<row>-20v": the row's variety-trained twin (docs/training.md,
  // "Samples worth drawing"): Social GAN's variety loss with k = 20, taken
  // per agent with one z per agent, and sample 0 at z = 0 trained as the
  // point prediction. Social GAN's own rule (one z and one best sample per
  // window, every sample random) is the same row with variety_per_agent,
  // mode_first_sample false and noise_mix global.
  constexpr absl::string_view kVariety = "-20v";
  if (absl::EndsWith(row, kVariety)) {
    row.remove_suffix(kVariety.size());
    c.best_k = 20;
    c.variety_per_agent = true;
    c.noise_mix = NoiseMix::kPerAgent;
    c.mode_first_sample = true;
  }
  if (row == "sgan") {
    c.use_maps = false;
    c.use_labels = false;
    c.use_pooling = false;
  } else if (row == "sgan-p") {
    c.use_maps = false;
    c.use_labels = false;
  } else if (row == "ours") {
  } else if (row == "ours-no-pooling") {
    c.use_pooling = false;
  } else if (row == "ours-no-labels") {
    c.use_labels = false;
  } else {
    return absl::InvalidArgumentError(absl::StrCat(
        "unknown model row '", row,
        "' (expected sgan, sgan-p, ours, ours-no-pooling, ours-no-labels, "
        "each optionally with the variety suffix -20v)"));
  }
  return c;
}

}  // namespace dcm::predictor
