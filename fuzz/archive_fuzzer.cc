// The map and weights archive readers (predictor/deep_context_model.h):
// ReadMapFile, DeepContextModel::LoadMap and LoadNetworks (LoadModule) on
// the fuzz bytes as map.pt and as generator.pt of a tiny model, each input
// twice: as it is, and with its stored records' CRCs recomputed
// (zip_crc.h), so that mutations inside a record pass the CRC check and
// reach the pickle reader (predictor/torch_archive.cc). These readers no
// longer call LibTorch's (which this target crashed and drove to 4 GB
// allocations: fuzz/README.md); the code they run instead is this
// project's and libzip's, instrumented in the fuzz build. Properties: no
// crash, no allocation beyond libFuzzer's limit; a refused LoadMap /
// LoadNetworks leaves the model's tensors unchanged (bit for bit); an
// accepted map is finite.
#include <torch/torch.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "fuzz/fuzz_util.h"
#include "fuzz/zip_crc.h"
#include "predictor/deep_context_model.h"

namespace {

namespace fs = std::filesystem;
using dcm::predictor::DeepContextModel;

struct Fixture {
  std::unique_ptr<DeepContextModel> model;
  std::string dir;  // networks of `model`; generator.pt rewritten per input
  torch::Tensor map0;
  torch::Tensor generator0;
};

Fixture& GetFixture() {
  static Fixture* const f = [] {
    at::set_num_threads(1);
    torch::manual_seed(1);
    dcm::predictor::ModelConfig config;
    config.resnet_base_width = 8;
    config.pool_hidden = 64;
    config.mlp_dim = 32;
    auto model = DeepContextModel::Create(config, {{64, 80}});
    if (!model.ok()) std::abort();
    auto* fixture = new Fixture;
    fixture->model = std::move(*model);
    char dir[] = "/dev/shm/dcm-fuzz-archive-XXXXXX";
    if (::mkdtemp(dir) == nullptr) std::abort();
    fixture->dir = dir;
    if (!fixture->model->SaveNetworks(fixture->dir).ok()) std::abort();
    return fixture;
  }();
  return *f;
}

// Copies of every parameter, compared bit for bit (NaN-safe).
std::vector<torch::Tensor> Snapshot(torch::nn::Module& m) {
  std::vector<torch::Tensor> out;
  for (const auto& p : m.parameters()) out.push_back(p.detach().clone());
  return out;
}

bool Unchanged(torch::nn::Module& m, const std::vector<torch::Tensor>& before) {
  const auto now = m.parameters();
  if (now.size() != before.size()) return false;
  for (size_t i = 0; i < now.size(); ++i) {
    const auto a = now[i].detach().contiguous();
    const auto& b = before[i];
    if (a.sizes() != b.sizes() ||
        std::memcmp(a.data_ptr(), b.data_ptr(), a.numel() * a.element_size()) != 0)
      return false;
  }
  return true;
}

void Exercise(const std::string& bytes) {
  Fixture& f = GetFixture();
  const auto* data = reinterpret_cast<const uint8_t*>(bytes.data());
  const size_t size = bytes.size();
  const std::string file = dcm::fuzz::AsFile(data, size);

  const auto map = dcm::predictor::ReadMapFile(file);
  if (map.ok()) DCM_FUZZ_CHECK(map->defined());

  auto& maps = f.model->maps();
  const auto before = Snapshot(*maps);
  const absl::Status loaded = f.model->LoadMap(0, file);
  if (loaded.ok()) {
    DCM_FUZZ_CHECK(map.ok());
    // What LoadMap accepts is finite (a NaN map would make every
    // prediction NaN).
    for (const auto& p : maps->parameters()) DCM_FUZZ_CHECK(torch::isfinite(p).all().item<bool>());
  } else {
    DCM_FUZZ_CHECK(!loaded.message().empty());
    DCM_FUZZ_CHECK(Unchanged(*maps, before));
  }

  {
    std::ofstream out(f.dir + "/generator.pt", std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  auto& generator = *f.model->generator();
  const auto g_before = Snapshot(generator);
  const absl::Status networks = f.model->LoadNetworks(f.dir);
  if (!networks.ok()) {
    DCM_FUZZ_CHECK(!networks.message().empty());
    DCM_FUZZ_CHECK(Unchanged(generator, g_before));
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  Exercise(bytes);
  const std::string fixed = dcm::fuzz::WithStoredCrcsFixed(bytes);
  if (fixed != bytes) Exercise(fixed);
  return 0;
}
