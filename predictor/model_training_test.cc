// Tests of DeepContextModel: optimiser steps and the maps, checkpoints,
// prediction, and an overfit check of the whole generator.
#include <sys/resource.h>
#include <sys/wait.h>
#include <torch/torch.h>
#include <unistd.h>
#include <zip.h>

#include <csignal>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "predictor/deep_context_model.h"
#include "predictor/losses.h"
#include "predictor/model_test_util.h"
#include "predictor/torch_archive.h"

namespace dcm::predictor {
namespace {

namespace fs = std::filesystem;
using testing::MakeBatch;
using testing::PatchMask;
using testing::RandomizeOutputLayer;
using testing::SmallConfig;

// testing::TorchThreadsEnvironment is registered once for the executable, in
// model_test.cc.

std::unique_ptr<DeepContextModel> MakeModel(const ModelConfig& c,
                                            std::vector<MapSize> scenes,
                                            uint64_t seed) {
  torch::manual_seed(seed);
  auto m = DeepContextModel::Create(c, scenes);
  EXPECT_TRUE(m.ok()) << m.status();
  // Away from the residual decoder's constant-velocity start, so the
  // predictions depend on the weights, the noise and the maps.
  RandomizeOutputLayer((*m)->generator());
  return std::move(m).value();
}

std::string TempDir(const std::string& name) {
  const fs::path p =
      fs::path(::testing::TempDir()) /
      ("dcm_model_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

std::vector<torch::Tensor> Snapshot(const std::vector<torch::Tensor>& params) {
  std::vector<torch::Tensor> out;
  for (const auto& p : params) out.push_back(p.detach().clone());
  return out;
}

bool AllEqual(const std::vector<torch::Tensor>& a,
              const std::vector<torch::Tensor>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!torch::equal(a[i], b[i].detach())) return false;
  }
  return true;
}

TEST(DeepContextModelTest, ParameterGroupsAreDisjoint) {
  auto m = MakeModel(SmallConfig(), {{60, 80}, {40, 50}}, 1);
  std::set<const void*> g, d;
  for (const auto& p : m->generator_parameters()) g.insert(p.data_ptr());
  for (const auto& p : m->discriminator_parameters()) d.insert(p.data_ptr());
  for (const void* p : d) EXPECT_EQ(g.count(p), 0u);
  EXPECT_EQ(g.count(m->maps()->map(0).data_ptr()), 1u);
  EXPECT_EQ(g.count(m->maps()->map(1).data_ptr()), 1u);
  EXPECT_EQ(g.size(), m->generator()->parameters().size() + 2 +
                          m->auxiliary()->parameters().size());
  auto sgan = MakeModel(*ModelConfigForRow("sgan-p"), {{60, 80}}, 1);
  EXPECT_EQ(sgan->generator_parameters().size(),
            sgan->generator()->parameters().size());
  EXPECT_EQ(sgan->maps_or_null(), nullptr);
  EXPECT_TRUE(sgan->auxiliary().is_empty());
}

TEST(DeepContextModelTest,
     DiscriminatorStepKeepsMapsGeneratorStepChangesOnlyUsedPatches) {
  const ModelConfig c = SmallConfig();
  auto m = MakeModel(c, {{90, 120}, {90, 120}}, 2);
  const TrajectoryBatch batch = MakeBatch({3, 1, 2}, c.obs_len, c.pred_len);
  torch::optim::Adam d_opt(m->discriminator_parameters(),
                           torch::optim::AdamOptions(1e-2));
  torch::optim::Adam g_opt(m->generator_parameters(),
                           torch::optim::AdamOptions(1e-2));
  const auto maps_before = Snapshot(m->maps()->parameters());
  const auto gen_before = Snapshot(m->generator()->parameters());
  const auto disc_before = Snapshot(m->discriminator_parameters());

  // Discriminator step, fake NOT detached (as SGAN): gradients may reach G,
  // but the maps enter D detached and are not in D's optimiser.
  {
    d_opt.zero_grad();
    const torch::Tensor pred =
        m->generator()->forward(batch, m->maps_or_null());
    const torch::Tensor fake = m->discriminator()->forward(
        FullFakeAbs(batch, pred), FullFakeRel(batch, pred), batch,
        m->maps_or_null());
    const torch::Tensor real = m->discriminator()->forward(
        FullRealAbs(batch), FullRealRel(batch), batch, m->maps_or_null());
    DiscriminatorLoss(real, fake, c).backward();
    d_opt.step();
  }
  EXPECT_TRUE(AllEqual(maps_before, m->maps()->parameters()));
  EXPECT_TRUE(AllEqual(gen_before, m->generator()->parameters()));
  EXPECT_FALSE(AllEqual(disc_before, m->discriminator_parameters()));

  // Generator step on all of L_G with explicit aux corners.
  const auto disc_after_d = Snapshot(m->discriminator_parameters());
  const torch::Tensor corners0 = torch::tensor({{50, 20}}, torch::kLong);
  const torch::Tensor corners1 = torch::tensor({{40, 10}}, torch::kLong);
  {
    d_opt.zero_grad();
    g_opt.zero_grad();
    const torch::Tensor pred =
        m->generator()->forward(batch, m->maps_or_null());
    const torch::Tensor fake = m->discriminator()->forward(
        FullFakeAbs(batch, pred), FullFakeRel(batch, pred), batch,
        m->maps_or_null());
    std::vector<SceneAuxInputs> aux_in = {
        {.scene = 0,
         .image = torch::rand({3, 90, 120}),
         .labels = torch::randint(-1, 2, {2, 90, 120}).to(torch::kFloat),
         .corners = corners0},
        {.scene = 1,
         .image = torch::rand({3, 90, 120}),
         .labels = {},
         .corners = corners1}};
    const AuxLosses aux = m->auxiliary()->forward(*m->maps(), aux_in);
    const GeneratorLossTerms l =
        TotalGeneratorLoss(c, aux, GeneratorAdversarialLoss(fake, c),
                           TrajectoryL2Loss(pred, batch.pred_rel, batch.scale));
    ASSERT_TRUE(std::isfinite(l.total.item<double>()));
    l.total.backward();
    g_opt.step();
  }
  EXPECT_TRUE(AllEqual(disc_after_d, m->discriminator_parameters()));
  for (int64_t s = 0; s < 2; ++s) {
    const torch::Tensor changed =
        (m->maps()->map(s).detach() != maps_before[s]).any(0);  // [H, W]
    const torch::Tensor rows = (batch.scene == s).nonzero().select(1, 0);
    const torch::Tensor traj_mask =
        PatchMask(90, 120, batch.obs_abs.index_select(1, rows).reshape({-1, 2}),
                  c.patch_size);
    const torch::Tensor aux_centre =
        (s == 0 ? corners0 : corners1).to(torch::kFloat) + c.aux_patch_size / 2;
    const torch::Tensor aux_mask = PatchMask(
        90, 120, aux_centre, c.aux_patch_size, s == 0 ? kMapDecoderSHalo : 0);
    EXPECT_TRUE(changed.any().item<bool>()) << s;
    EXPECT_FALSE((changed & ~(traj_mask | aux_mask)).any().item<bool>()) << s;
    EXPECT_TRUE((changed & traj_mask & ~aux_mask).any().item<bool>()) << s;
    EXPECT_TRUE((changed & aux_mask & ~traj_mask).any().item<bool>()) << s;
  }
}

TEST(DeepContextModelTest, SaveLoadRoundTripGivesBitIdenticalPredictions) {
  const ModelConfig c = SmallConfig();
  auto a = MakeModel(c, {{60, 80}, {50, 70}}, 3);
  const std::string dir = TempDir("roundtrip");
  ASSERT_TRUE(a->Save(dir).ok());
  EXPECT_TRUE(fs::exists(fs::path(dir) / "generator.pt"));
  EXPECT_TRUE(fs::exists(fs::path(dir) / "discriminator.pt"));
  EXPECT_TRUE(fs::exists(fs::path(dir) / "map_auxiliary.pt"));
  EXPECT_TRUE(fs::exists(fs::path(dir) / "maps" / "1" / "map.pt"));
  auto b = MakeModel(c, {{60, 80}, {50, 70}}, 99);
  const TrajectoryBatch batch = MakeBatch({2, 1, 3}, c.obs_len, c.pred_len);
  auto pa = a->Predict(batch, 4, at::detail::createCPUGenerator(5));
  auto pb0 = b->Predict(batch, 4, at::detail::createCPUGenerator(5));
  ASSERT_TRUE(pa.ok() && pb0.ok());
  EXPECT_FALSE(torch::equal(*pa, *pb0));
  const absl::Status st = b->Load(dir);
  ASSERT_TRUE(st.ok()) << st;
  auto pb = b->Predict(batch, 4, at::detail::createCPUGenerator(5));
  ASSERT_TRUE(pb.ok());
  EXPECT_TRUE(torch::equal(*pa, *pb));
  for (int64_t s = 0; s < 2; ++s)
    EXPECT_TRUE(torch::equal(a->maps()->map(s), b->maps()->map(s)));
  // Explicit noise gives the same as the generator stream it came from.
  auto pn =
      b->Predict(batch, 1, c10::nullopt, torch::zeros({1, 3, c.noise_dim}));
  ASSERT_TRUE(pn.ok());
  auto pn2 =
      a->Predict(batch, 1, c10::nullopt, torch::zeros({1, 3, c.noise_dim}));
  EXPECT_TRUE(torch::equal(*pn, *pn2));
  fs::remove_all(dir);
}

TEST(DeepContextModelTest, LoadWithWrongShapesFailsCleanly) {
  const ModelConfig c = SmallConfig();
  auto a = MakeModel(c, {{60, 80}}, 4);
  const std::string dir = TempDir("wrong");
  ASSERT_TRUE(a->Save(dir).ok());
  const std::string map_file =
      (fs::path(dir) / "maps" / "0" / "map.pt").string();

  // Wrong map size.
  auto wide = MakeModel(c, {{60, 81}}, 4);
  absl::Status s = wide->Load(dir);
  ASSERT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find(map_file), std::string::npos) << s;
  EXPECT_NE(s.message().find("[2, 60, 80]"), std::string::npos) << s;
  EXPECT_NE(s.message().find("[2, 60, 81]"), std::string::npos) << s;

  // Wrong F: the map file and the networks both refuse.
  ModelConfig c3 = c;
  c3.map_features = 3;
  auto f3 = MakeModel(c3, {{60, 80}}, 4);
  s = f3->LoadMap(0, map_file);
  ASSERT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("expected [3, 60, 80]"), std::string::npos) << s;
  s = f3->Load(dir);
  ASSERT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("generator.pt"), std::string::npos) << s;
  EXPECT_NE(s.message().find("map_decoder"), std::string::npos) << s;

  // Other network sizes.
  ModelConfig h = c;
  h.encoder_hidden = 48;
  auto hm = MakeModel(h, {{60, 80}}, 4);
  const auto before = Snapshot(hm->generator()->parameters());
  s = hm->LoadNetworks(dir);
  ASSERT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("expected"), std::string::npos) << s;
  // All or nothing per file: the failed load changed no parameter.
  EXPECT_TRUE(AllEqual(before, hm->generator()->parameters()));

  // Missing files, garbage files, a missing tensor.
  EXPECT_EQ(a->Load(dir + "/nope").code(), absl::StatusCode::kNotFound);
  { std::ofstream(map_file, std::ios::trunc) << "not a torch archive"; }
  s = a->LoadMap(0, map_file);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << s;
  EXPECT_NE(s.message().find(map_file), std::string::npos) << s;
  ModelConfig nopool = c;
  nopool.use_pooling = false;  // smaller generator: saved without pool weights
  const std::string dir2 = TempDir("nopool");
  ASSERT_TRUE(MakeModel(nopool, {{60, 80}}, 4)->SaveNetworks(dir2).ok());
  s = a->LoadNetworks(dir2);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << s;
  EXPECT_NE(s.message().find("pool"), std::string::npos) << s;
  fs::remove_all(dir);
  fs::remove_all(dir2);
}

// Regression (scripts/publish-soak): LibTorch's file writer threw again from
// PyTorchStreamWriter's destructor when a write failed, and a full disk
// terminated the process. A map or network file that does not fit is now a
// RESOURCE_EXHAUSTED status, in a process that goes on.
TEST(DeepContextModelTest, AFullDiskWhileSavingIsAStatusNotATermination) {
  const std::string dir = TempDir("full_disk_save");
  auto model = DeepContextModel::Create(SmallConfig(), {{40, 50}});
  ASSERT_TRUE(model.ok());
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::signal(SIGXFSZ, SIG_IGN);
    const rlimit r{2048, 2048};
    if (::setrlimit(RLIMIT_FSIZE, &r) != 0) ::_exit(100);
    const absl::Status map = (*model)->SaveMap(0, dir + "/map.pt");
    const absl::Status networks = (*model)->SaveNetworks(dir + "/net");
    ::_exit(absl::IsResourceExhausted(map) && absl::IsResourceExhausted(networks) ? 0 : 1);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status)) << "signal " << WTERMSIG(status);
  EXPECT_EQ(WEXITSTATUS(status), 0);
  // The same writes without the limit succeed and read back.
  ASSERT_TRUE((*model)->SaveMap(0, dir + "/map.pt").ok());
  EXPECT_TRUE(ReadMapFile(dir + "/map.pt").ok());
  fs::remove_all(dir);
}

// Regression (fuzz/archive_fuzzer): LibTorch does not check an archive's
// CRCs, so a corrupted map or weights file loaded as garbage, NaNs
// included, and every prediction became NaN. Non-finite tensors are refused
// and the model keeps what it had.
TEST(DeepContextModelTest, NonFiniteMapsAndWeightsAreRefused) {
  const std::string dir = TempDir("non_finite");
  auto model = DeepContextModel::Create(SmallConfig(), {{40, 50}});
  ASSERT_TRUE(model.ok());
  ASSERT_TRUE((*model)->Save(dir).ok());
  const torch::Tensor map = (*model)->maps()->map(0).detach().clone();
  torch::Tensor bad = map.clone();
  bad.view(-1)[3] = std::nan("");
  ASSERT_TRUE(WriteMapFile(bad, dir + "/nan_map.pt").ok());
  const absl::Status loaded = (*model)->LoadMap(0, dir + "/nan_map.pt");
  EXPECT_EQ(loaded.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(loaded.message().find("1 non-finite values"), std::string::npos) << loaded;
  EXPECT_TRUE(torch::equal((*model)->maps()->map(0), map));
  EXPECT_EQ(ReadMapFile(dir + "/nan_map.pt").status().code(), absl::StatusCode::kDataLoss);

  // A generator whose weights hold an infinity.
  auto other = DeepContextModel::Create(SmallConfig(), {{40, 50}});
  ASSERT_TRUE(other.ok());
  {
    torch::NoGradGuard no_grad;
    (*other)->generator()->parameters()[0].view(-1)[0] = INFINITY;
  }
  ASSERT_TRUE((*other)->SaveNetworks(dir + "/inf").ok());
  const torch::Tensor first = (*model)->generator()->parameters()[0].detach().clone();
  const absl::Status networks = (*model)->LoadNetworks(dir + "/inf");
  EXPECT_EQ(networks.code(), absl::StatusCode::kDataLoss) << networks;
  EXPECT_TRUE(torch::equal((*model)->generator()->parameters()[0], first));
  fs::remove_all(dir);
}

// Rewrites record `name` of the zip `file` through `edit` (libzip writes
// the new CRC, so only the content is wrong).
void EditRecord(const std::string& file, const std::string& name,
                const std::function<void(std::string&)>& edit) {
  int error = 0;
  zip_t* z = zip_open(file.c_str(), 0, &error);
  ASSERT_NE(z, nullptr) << error;
  const zip_int64_t index = zip_name_locate(z, name.c_str(), 0);
  ASSERT_GE(index, 0) << name;
  zip_stat_t st;
  ASSERT_EQ(zip_stat_index(z, index, 0, &st), 0);
  std::string content(st.size, '\0');
  zip_file_t* in = zip_fopen_index(z, index, 0);
  ASSERT_EQ(zip_fread(in, content.data(), st.size), static_cast<zip_int64_t>(st.size));
  zip_fclose(in);
  edit(content);
  zip_source_t* src = zip_source_buffer(z, content.data(), content.size(), 0);
  ASSERT_EQ(zip_file_replace(z, index, src, 0), 0);
  ASSERT_EQ(zip_set_file_compression(z, index, ZIP_CM_STORE, 0), 0);
  ASSERT_EQ(zip_close(z), 0) << zip_strerror(z);
}

// Regression (fuzz/archive_fuzzer): a generator.pt whose data.pkl declared
// a 4 GB string made LibTorch's unpickler allocate and fill 4.2 GB, and a
// flipped byte in a tensor record loaded as a wrong weight. Every file the
// model writes passes CheckTorchArchive; these two are refused before
// LibTorch reads them, and the model keeps its weights.
TEST(DeepContextModelTest, ArchivesTheCheckRefusesNeverReachLibTorch) {
  const std::string dir = TempDir("archive_check");
  auto model = DeepContextModel::Create(SmallConfig(), {{40, 50}});
  ASSERT_TRUE(model.ok());
  ASSERT_TRUE((*model)->Save(dir).ok());
  int checked = 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.path().extension() != ".pt") continue;
    EXPECT_TRUE(CheckTorchArchive(entry.path().string()).ok())
        << CheckTorchArchive(entry.path().string());
    ++checked;
  }
  EXPECT_GE(checked, 4);  // generator, discriminator, auxiliary, a map

  const std::string generator = dir + "/generator.pt";
  fs::copy_file(generator, dir + "/generator.good");
  EditRecord(generator, "archive/data.pkl", [](std::string& pickle) {
    const size_t at = pickle.find('X');  // the first BINUNICODE
    ASSERT_NE(at, std::string::npos);
    pickle.replace(at + 1, 4, std::string("\x00\x00\x00\xf0", 4));
  });
  const torch::Tensor first = (*model)->generator()->parameters()[0].detach().clone();
  absl::Status s = (*model)->LoadNetworks(dir);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(s.message().find("declares 4026531840 bytes"), std::string::npos) << s;

  fs::copy_file(dir + "/generator.good", generator, fs::copy_options::overwrite_existing);
  std::string bytes;
  {
    std::ifstream in(generator, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  // The first tensor record starts after the first local header's name and
  // extra field; flip a byte inside it.
  const size_t data = 30 + static_cast<uint8_t>(bytes[26]) + static_cast<uint8_t>(bytes[28]);
  bytes[data + 1] ^= 0x40;
  std::ofstream(generator, std::ios::binary | std::ios::trunc) << bytes;
  s = (*model)->LoadNetworks(dir);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(s.message().find("CRC"), std::string::npos) << s;
  EXPECT_TRUE(torch::equal((*model)->generator()->parameters()[0], first));
  fs::remove_all(dir);
}

TEST(DeepContextModelTest, PredictShapesInferenceModeAndErrors) {
  const ModelConfig c = SmallConfig();
  auto m = MakeModel(c, {{60, 80}, {60, 80}}, 5);
  const TrajectoryBatch batch = MakeBatch({2, 1}, c.obs_len, c.pred_len);
  TrajectoryBatch infer = batch;
  infer.pred_abs = infer.pred_rel = torch::Tensor();
  auto p = m->Predict(infer, 3);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->sizes(), (std::vector<int64_t>{3, c.pred_len, 3, 2}));
  EXPECT_TRUE(p->is_inference());
  // Samples differ (noise), each is an absolute trajectory.
  EXPECT_FALSE(torch::equal((*p)[0], (*p)[1]));
  TrajectoryBatch bad = infer;
  bad.scene = torch::tensor({0, 0, 7}, torch::kLong);
  EXPECT_EQ(m->Predict(bad, 1).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(m->Predict(infer, 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(m->Predict(infer, 2, c10::nullopt, torch::zeros({1, 2, 8}))
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(DeepContextModel::Create(c, {{0, 5}}).ok());
}

TEST(DeepContextModelTest, AdamOverfitsATinyBatch) {
  const auto t0 = std::chrono::steady_clock::now();
  const ModelConfig c = SmallConfig();
  auto m = MakeModel(c, {{60, 80}, {60, 80}}, 6);
  const TrajectoryBatch batch = MakeBatch({3, 2, 1}, c.obs_len, c.pred_len);
  torch::optim::Adam opt(m->generator_parameters(),
                         torch::optim::AdamOptions(5e-3));
  double first = 0, last = 0;
  for (int step = 0; step < 300; ++step) {
    opt.zero_grad();
    const torch::Tensor pred =
        m->generator()->forward(batch, m->maps_or_null());
    const torch::Tensor loss =
        TrajectoryL2Loss(pred, batch.pred_rel, batch.scale);
    loss.backward();
    opt.step();
    if (step == 0) first = loss.item<double>();
    last = loss.item<double>();
  }
  EXPECT_LT(last, 0.05 * first) << "first " << first << " last " << last;
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
          .count();
  RecordProperty("seconds", std::to_string(secs));
}

}  // namespace
}  // namespace dcm::predictor

namespace dcm::predictor {
namespace {

// Not a test: times one D step and one G step at the paper's sizes (32
// windows of 6 agents, 5 scenes of 576 x 720, default config). Run with
// --gtest_also_run_disabled_tests --gtest_filter=*Benchmark*.
TEST(DeepContextModelTest, DISABLED_BenchmarkPaperSizedSteps) {
  const ModelConfig c;
  std::vector<MapSize> scenes(5, MapSize{576, 720});
  auto m = MakeModel(c, scenes, 7);
  TrajectoryBatch batch = MakeBatch(std::vector<int64_t>(32, 6), c.obs_len,
                                    c.pred_len, 5, 1, 720, 576);
  batch.scene = batch.scene.clone();
  torch::optim::Adam d_opt(m->discriminator_parameters(),
                           torch::optim::AdamOptions(5e-3));
  torch::optim::Adam g_opt(m->generator_parameters(),
                           torch::optim::AdamOptions(5e-3));
  std::vector<SceneAuxInputs> aux_in;
  for (int64_t s = 0; s < 5; ++s) {
    aux_in.push_back(
        {.scene = s,
         .image = torch::rand({3, 576, 720}),
         .labels = torch::randint(-1, 2, {2, 576, 720}).to(torch::kFloat),
         .corners = SampleAuxCorners(576, 720, c.aux_patch_size,
                                     c.aux_patches_per_scene,
                                     at::detail::createCPUGenerator(s))});
  }
  for (int rep = 0; rep < 3; ++rep) {
    auto t0 = std::chrono::steady_clock::now();
    d_opt.zero_grad();
    torch::Tensor pred;
    {
      torch::NoGradGuard ng;
      pred = m->generator()->forward(batch, m->maps_or_null());
    }
    DiscriminatorLoss(
        m->discriminator()->forward(FullRealAbs(batch), FullRealRel(batch),
                                    batch, m->maps_or_null()),
        m->discriminator()->forward(FullFakeAbs(batch, pred),
                                    FullFakeRel(batch, pred), batch,
                                    m->maps_or_null()))
        .backward();
    d_opt.step();
    auto t1 = std::chrono::steady_clock::now();
    g_opt.zero_grad();
    pred = m->generator()->forward(batch, m->maps_or_null());
    const torch::Tensor fake = m->discriminator()->forward(
        FullFakeAbs(batch, pred), FullFakeRel(batch, pred), batch,
        m->maps_or_null());
    auto t2 = std::chrono::steady_clock::now();
    const AuxLosses aux = m->auxiliary()->forward(*m->maps(), aux_in);
    auto t3 = std::chrono::steady_clock::now();
    TotalGeneratorLoss(c, aux, GeneratorAdversarialLoss(fake),
                       TrajectoryL2Loss(pred, batch.pred_rel, batch.scale))
        .total.backward();
    g_opt.step();
    auto t4 = std::chrono::steady_clock::now();
    auto ms = [](auto a, auto b) {
      return std::chrono::duration<double, std::milli>(b - a).count();
    };
    std::printf(
        "B=%ld  D step %.0f ms | G fwd %.0f ms, aux fwd %.0f ms, G bwd+step "
        "%.0f ms\n",
        static_cast<long>(batch.num_agents()), ms(t0, t1), ms(t1, t2),
        ms(t2, t3), ms(t3, t4));
  }
}

}  // namespace
}  // namespace dcm::predictor
