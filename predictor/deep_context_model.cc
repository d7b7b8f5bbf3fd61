#include "predictor/deep_context_model.h"

#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "predictor/torch_archive.h"
#include "predictor/torch_call.h"

namespace dcm::predictor {
namespace {

namespace fs = std::filesystem;

constexpr char kGeneratorFile[] = "generator.pt";
constexpr char kDiscriminatorFile[] = "discriminator.pt";
constexpr char kAuxiliaryFile[] = "map_auxiliary.pt";
constexpr char kMapKey[] = "map";

std::string Shape(c10::IntArrayRef sizes) {
  std::string s = "[";
  for (size_t d = 0; d < sizes.size(); ++d)
    absl::StrAppend(&s, d == 0 ? "" : ", ", sizes[d]);
  return s + "]";
}

// Archive keys cannot hold the '.' of nested parameter names.
std::string Key(const std::string& name) {
  return absl::StrReplaceAll(name, {{".", "__"}});
}

// TorchCall with the error code first, as this file's call sites read.
template <typename Fn>
absl::Status Guard(absl::StatusCode code, const std::string& what, Fn&& f) {
  return TorchCall(what, std::forward<Fn>(f), code);
}

// Values that are NaN or infinite in a floating tensor (0 otherwise).
// LibTorch's archive reader does not check the zip CRCs, so a corrupted
// file can load as garbage; a non-finite weight or map value would make
// every prediction NaN (found by fuzz/archive_fuzzer).
int64_t NonFinite(const torch::Tensor& t) {
  if (!t.is_floating_point()) return 0;
  return t.numel() - torch::isfinite(t).sum().item<int64_t>();
}

absl::Status EnsureParent(const std::string& file) {
  std::error_code ec;
  const fs::path parent = fs::path(file).parent_path();
  if (!parent.empty()) fs::create_directories(parent, ec);
  if (ec) {
    return absl::InternalError(
        absl::StrCat(file, ": cannot create directory: ", ec.message()));
  }
  return absl::OkStatus();
}

absl::Status SaveModule(const torch::nn::Module& module,
                        const std::string& file) {
  absl::Status s = EnsureParent(file);
  if (!s.ok()) return s;
  return SaveToFile(file, [&](std::ostream& out) {
    torch::serialize::OutputArchive archive;
    for (const auto& p : module.named_parameters(/*recurse=*/true)) {
      archive.write(Key(p.key()), p.value().detach(), /*is_buffer=*/false);
    }
    for (const auto& b : module.named_buffers(/*recurse=*/true)) {
      archive.write(Key(b.key()), b.value().detach(), /*is_buffer=*/true);
    }
    archive.save_to(out);
  });
}

c10::optional<torch::ScalarType> ScalarType(const std::string& dtype) {
  static const auto* const types = new std::map<std::string, torch::ScalarType>{
      {"Float", torch::kFloat}, {"Double", torch::kDouble}, {"Half", torch::kHalf},
      {"BFloat16", torch::kBFloat16}, {"Long", torch::kLong}, {"Int", torch::kInt},
      {"Short", torch::kShort}, {"Char", torch::kChar}, {"Byte", torch::kByte}};
  const auto it = types->find(dtype);
  if (it == types->end()) return c10::nullopt;
  return it->second;
}

// The tensors of a module archive (map.pt, generator.pt, ...) by name, read
// by ReadTensorArchive and copied into tensors LibTorch owns. LibTorch's own
// reader (InputArchive) never sees these files: it trusts them
// (predictor/torch_archive.h).
absl::StatusOr<std::map<std::string, torch::Tensor>> ReadTensors(
    const std::string& file) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec))
    return absl::NotFoundError(absl::StrCat(file, ": no such file"));
  absl::StatusOr<std::map<std::string, TensorSpec>> specs = ReadTensorArchive(file);
  if (!specs.ok()) return specs.status();
  std::map<std::string, torch::Tensor> tensors;
  absl::Status s = Guard(absl::StatusCode::kDataLoss, file, [&]() -> absl::Status {
    for (const auto& [name, spec] : *specs) {
      const c10::optional<torch::ScalarType> type = ScalarType(spec.dtype);
      if (!type.has_value()) {
        return absl::DataLossError(absl::StrCat(file, ": tensor '", name,
                                                "' has storage type ", spec.dtype));
      }
      const int64_t numel = static_cast<int64_t>(spec.storage->size()) / spec.item_size;
      // from_blob does not write; the storage is read-only to this view and
      // the clone copies out of it (inside it: ReadTensorArchive checks).
      const torch::Tensor storage = torch::from_blob(
          const_cast<char*>(spec.storage->data()), {numel}, torch::dtype(*type));
      tensors[name] = storage.as_strided(spec.sizes, spec.strides, spec.offset)
                          .clone(at::MemoryFormat::Contiguous);
    }
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return tensors;
}

// Reads every parameter and buffer of `module` from `file`, checks names,
// shapes and dtypes, and only then copies them in (all or nothing).
absl::Status LoadModule(torch::nn::Module& module, const std::string& file) {
  absl::StatusOr<std::map<std::string, torch::Tensor>> archive = ReadTensors(file);
  if (!archive.ok()) return archive.status();
  absl::Status s;
  struct Item {
    torch::Tensor target;
    torch::Tensor loaded;
  };
  std::vector<Item> items;
  auto collect = [&](const std::string& name,
                     const torch::Tensor& target) -> absl::Status {
    const auto it = archive->find(Key(name));
    if (it == archive->end()) {
      return absl::DataLossError(
          absl::StrCat(file, ": tensor '", name, "' is missing"));
    }
    const torch::Tensor& loaded = it->second;
    if (loaded.sizes() != target.sizes()) {
      return absl::InvalidArgumentError(absl::StrCat(
          file, ": tensor '", name, "' has shape ", Shape(loaded.sizes()),
          ", expected ", Shape(target.sizes())));
    }
    if (loaded.scalar_type() != target.scalar_type()) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": tensor '", name, "' has dtype ",
                       c10::toString(loaded.scalar_type()), ", expected ",
                       c10::toString(target.scalar_type())));
    }
    if (const int64_t bad = NonFinite(loaded); bad > 0) {
      return absl::DataLossError(absl::StrCat(file, ": tensor '", name,
                                              "' has ", bad,
                                              " non-finite values"));
    }
    items.push_back({target, loaded});
    return absl::OkStatus();
  };
  for (const auto& p : module.named_parameters(true)) {
    if (!(s = collect(p.key(), p.value())).ok()) return s;
  }
  for (const auto& b : module.named_buffers(true)) {
    if (!(s = collect(b.key(), b.value())).ok()) return s;
  }
  return Guard(absl::StatusCode::kInternal, file, [&]() -> absl::Status {
    torch::NoGradGuard no_grad;
    for (Item& item : items) item.target.copy_(item.loaded);
    return absl::OkStatus();
  });
}

}  // namespace

absl::StatusOr<std::unique_ptr<DeepContextModel>> DeepContextModel::Create(
    const ModelConfig& config, const std::vector<MapSize>& scenes) {
  absl::Status s = ValidateModelConfig(config);
  if (!s.ok()) return s;
  for (size_t i = 0; i < scenes.size(); ++i) {
    if (scenes[i].height <= 0 || scenes[i].width <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("scene ", i, " has map size ", scenes[i].height, " x ",
                       scenes[i].width));
    }
  }
  std::unique_ptr<DeepContextModel> model;
  s = Guard(absl::StatusCode::kInternal, "DeepContextModel::Create",
            [&]() -> absl::Status {
              model.reset(new DeepContextModel(config, scenes));
              return absl::OkStatus();
            });
  if (!s.ok()) return s;
  return model;
}

DeepContextModel::DeepContextModel(const ModelConfig& config,
                                   std::vector<MapSize> scenes)
    : config_(config), scenes_(std::move(scenes)) {
  generator_ = TrajectoryGenerator(config_);
  discriminator_ = TrajectoryDiscriminator(config_);
  maps_ = ContextMaps(ContextMapsOptions{.features = config_.map_features,
                                         .init_std = config_.map_init_std});
  for (const MapSize& m : scenes_) maps_->AddScene(m.height, m.width);
  if (config_.use_maps) auxiliary_ = MapAuxiliary(config_);
}

std::vector<torch::Tensor> DeepContextModel::generator_parameters() const {
  std::vector<torch::Tensor> params = generator_->parameters();
  if (config_.use_maps) {
    for (const auto& p : maps_->parameters()) params.push_back(p);
    for (const auto& p : auxiliary_->parameters()) params.push_back(p);
  }
  return params;
}

std::vector<torch::Tensor> DeepContextModel::discriminator_parameters() const {
  return discriminator_->parameters();
}

void DeepContextModel::train(bool on) {
  generator_->train(on);
  discriminator_->train(on);
  maps_->train(on);
  if (auxiliary_) auxiliary_->train(on);
}

absl::Status DeepContextModel::SaveNetworks(const std::string& dir) const {
  const fs::path d(dir);
  absl::Status s = SaveModule(*generator_, (d / kGeneratorFile).string());
  if (!s.ok()) return s;
  s = SaveModule(*discriminator_, (d / kDiscriminatorFile).string());
  if (!s.ok() || !config_.use_maps) return s;
  return SaveModule(*auxiliary_, (d / kAuxiliaryFile).string());
}

absl::Status DeepContextModel::LoadNetworks(const std::string& dir) {
  const fs::path d(dir);
  absl::Status s = LoadModule(*generator_, (d / kGeneratorFile).string());
  if (!s.ok()) return s;
  s = LoadModule(*discriminator_, (d / kDiscriminatorFile).string());
  if (!s.ok() || !config_.use_maps) return s;
  return LoadModule(*auxiliary_, (d / kAuxiliaryFile).string());
}

absl::StatusOr<torch::Tensor> ReadMapFile(const std::string& file) {
  absl::StatusOr<std::map<std::string, torch::Tensor>> archive = ReadTensors(file);
  if (!archive.ok()) return archive.status();
  const auto it = archive->find(kMapKey);
  if (it == archive->end())
    return absl::DataLossError(absl::StrCat(file, ": no tensor '", kMapKey, "'"));
  const torch::Tensor map = it->second;
  absl::Status s = Guard(absl::StatusCode::kDataLoss, file, [&]() -> absl::Status {
    if (const int64_t bad = NonFinite(map); bad > 0) {
      return absl::DataLossError(
          absl::StrCat(file, ": the map has ", bad, " non-finite values"));
    }
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return map;
}

absl::Status WriteMapFile(const torch::Tensor& map, const std::string& file) {
  return SaveToFile(file, [&](std::ostream& out) {
    torch::serialize::OutputArchive archive;
    archive.write(kMapKey, map, /*is_buffer=*/true);
    archive.save_to(out);
  });
}

absl::Status DeepContextModel::SaveMap(int64_t index,
                                       const std::string& file) const {
  if (index < 0 || index >= maps_->num_scenes()) {
    return absl::InvalidArgumentError(
        absl::StrCat("SaveMap: no scene ", index));
  }
  absl::Status s = EnsureParent(file);
  if (!s.ok()) return s;
  return WriteMapFile(maps_->map(index).detach(), file);
}

absl::Status DeepContextModel::LoadMap(int64_t index, const std::string& file) {
  if (index < 0 || index >= maps_->num_scenes()) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": LoadMap: no scene ", index));
  }
  absl::StatusOr<torch::Tensor> read = ReadMapFile(file);
  if (!read.ok()) return read.status();
  const torch::Tensor& loaded = *read;
  const torch::Tensor& target = maps_->map(index);
  if (loaded.sizes() != target.sizes() ||
      loaded.scalar_type() != target.scalar_type()) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": map of scene ", index, " has shape ", Shape(loaded.sizes()),
        " (", c10::toString(loaded.scalar_type()), "), expected ",
        Shape(target.sizes()), " (", c10::toString(target.scalar_type()),
        ") = [map_features, height, width]"));
  }
  return Guard(absl::StatusCode::kInternal, file, [&]() -> absl::Status {
    torch::NoGradGuard no_grad;
    maps_->map(index).copy_(loaded);
    return absl::OkStatus();
  });
}

absl::Status DeepContextModel::Save(const std::string& dir) const {
  absl::Status s = SaveNetworks(dir);
  if (!s.ok() || !config_.use_maps) return s;
  for (int64_t i = 0; i < maps_->num_scenes(); ++i) {
    s = SaveMap(
        i, (fs::path(dir) / "maps" / std::to_string(i) / "map.pt").string());
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

absl::Status DeepContextModel::Load(const std::string& dir) {
  absl::Status s = LoadNetworks(dir);
  if (!s.ok() || !config_.use_maps) return s;
  for (int64_t i = 0; i < maps_->num_scenes(); ++i) {
    s = LoadMap(
        i, (fs::path(dir) / "maps" / std::to_string(i) / "map.pt").string());
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

absl::StatusOr<torch::Tensor> DeepContextModel::Predict(
    const TrajectoryBatch& batch, int num_samples,
    c10::optional<at::Generator> generator, torch::Tensor noise) {
  if (num_samples < 1)
    return absl::InvalidArgumentError("Predict: num_samples must be >= 1");
  absl::Status s = ValidateBatch(batch, config_.obs_len, config_.pred_len,
                                 /*require_future=*/false,
                                 config_.use_maps ? maps_->num_scenes() : -1);
  if (!s.ok()) return s;
  if (noise.defined() && config_.noise_dim > 0) {
    const int64_t rows = config_.noise_mix == NoiseMix::kGlobal
                             ? batch.num_windows()
                             : batch.num_agents();
    if (noise.dim() != 3 || noise.size(0) != num_samples ||
        noise.size(1) != rows || noise.size(2) != config_.noise_dim) {
      return absl::InvalidArgumentError(absl::StrCat(
          "Predict: noise has shape ", Shape(noise.sizes()), ", expected [",
          num_samples, ", ", rows, ", ", config_.noise_dim, "]"));
    }
  }
  torch::Tensor result;
  s = Guard(absl::StatusCode::kInternal, "Predict", [&]() -> absl::Status {
    c10::InferenceMode guard;
    const torch::Tensor last =
        batch.obs_abs.select(0, batch.obs_abs.size(0) - 1);
    torch::Tensor z = noise;
    if (config_.noise_dim > 0 && !z.defined()) {
      std::vector<torch::Tensor> draws;
      draws.reserve(num_samples);
      for (int k = 0; k < num_samples; ++k)
        draws.push_back(SampleNoise(config_, batch, generator));
      z = WithModeSample(config_, torch::stack(draws));
    }
    // [K, P, B, 2] relative -> absolute along P.
    result = torch::cumsum(generator_->ForwardSamples(batch, maps_or_null(),
                                                      num_samples, z),
                           1) +
             last.unsqueeze(0).unsqueeze(0);
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return result;
}

absl::StatusOr<torch::Tensor> DeepContextModel::DecodeLabels(int64_t index) {
  if (!config_.use_maps) {
    return absl::FailedPreconditionError("DecodeLabels: the model has no maps");
  }
  if (index < 0 || index >= maps_->num_scenes()) {
    return absl::InvalidArgumentError(absl::StrCat("DecodeLabels: scene index ",
                                                   index, " not in [0, ",
                                                   maps_->num_scenes(), ")"));
  }
  torch::Tensor scores;
  absl::Status s =
      Guard(absl::StatusCode::kInternal, "DecodeLabels", [&]() -> absl::Status {
        c10::InferenceMode guard;
        scores =
            DecodeLabelScores(*auxiliary_->decoder_s(), maps_->map(index));
        return absl::OkStatus();
      });
  if (!s.ok()) return s;
  return scores;
}

}  // namespace dcm::predictor
