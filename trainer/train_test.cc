// Training end to end on a small synthetic scene: reproducible, resumable,
// checkpoints that round-trip and publish, corrupt checkpoints refused.
#include "trainer/train.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core.hpp>

#include "common/status.h"
#include "maps/labels.h"
#include "predictor/model_config.h"
#include "predictor/sample_selection.h"
#include "store/store.h"
#include "synth/synth.h"
#include "trainer/dataset.h"
#include "trainer/publish.h"
#include "trainer/scene_spec.h"
#include "trainer/test_util.h"

namespace dcm::trainer {
namespace {

// One small synthetic scene, prepared once for the whole suite.
class TrainTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(testing::FreshTempDir("train_test"));
    synth::Options options;
    options.seed = 5;
    options.num_frames = 500;
    ASSERT_TRUE(synth::WriteScene(options, *dir_ + "/data").ok());
    auto specs = ReadSceneFile(*dir_ + "/data/scenes.json");
    ASSERT_TRUE(specs.ok()) << specs.status();
    auto scene = LoadScene(specs->front(), *dir_ + "/data");
    ASSERT_TRUE(scene.ok()) << scene.status();
    scene_ = new SceneData(std::move(*scene));
    auto prepared = PrepareScene(*scene_, *dir_ + "/data", PrepareOptions{});
    ASSERT_TRUE(prepared.ok()) << prepared.status();
    training_ = new std::vector<SceneTrainingData>{std::move(*prepared)};
  }
  static void TearDownTestSuite() {
    delete training_;
    delete scene_;
    std::filesystem::remove_all(*dir_);
    delete dir_;
  }

  static TrainOptions SmallRun(const std::string& name, int epochs) {
    TrainOptions options;
    auto config = predictor::ModelConfigForRow("ours");
    EXPECT_TRUE(config.ok());
    options.model = *config;
    options.model.resnet_base_width = 8;
    options.model.aux_patches_per_scene = 1;
    options.epochs = epochs;
    options.batch_size = 16;
    options.seed = 11;
    options.progress = false;
    options.out_dir = *dir_ + "/" + name;
    options.run_name = name;
    return options;
  }

  static const Window& FirstTestWindow() {
    return training_->front().windows[2].front();
  }

  // Loads the model in `model_dir` with noise seed `seed` and predicts
  // `samples` samples for every agent of FirstTestWindow().
  static absl::StatusOr<std::vector<std::vector<predictor::Trajectory>>>
  PredictFirstTestWindow(const std::string& model_dir, uint64_t seed,
                         int samples, const SampleSelection& selection = {}) {
    ASSIGN_OR_RETURN(auto model,
                     LoadLearnedPredictor(model_dir, "model", 1, seed,
                                          /*zero_maps=*/false, {}, selection));
    std::vector<std::vector<Point2>> observed;
    for (const AgentWindow& agent : FirstTestWindow().agents) {
      observed.emplace_back(agent.pixel.begin(), agent.pixel.begin() + 10);
    }
    return model->Predict(*scene_, observed, 8, samples);
  }

  // SmallRun with the config of variety twin `row` (small networks, best_k
  // 4).
  static TrainOptions SmallTwinRun(const std::string& name,
                                   const std::string& row, int epochs) {
    TrainOptions options = SmallRun(name, epochs);
    auto config = predictor::ModelConfigForRow(row);
    EXPECT_TRUE(config.ok());
    const predictor::ModelConfig small = options.model;
    options.model = *config;
    options.model.resnet_base_width = small.resnet_base_width;
    options.model.aux_patches_per_scene = small.aux_patches_per_scene;
    options.model.best_k = 4;
    return options;
  }

  // Trains (once) the variety twin `row` for 3 epochs.
  static const absl::StatusOr<TrainResult>& VarietyRun(const std::string& row) {
    static auto* runs = new std::map<std::string, absl::StatusOr<TrainResult>>;
    auto it = runs->find(row);
    if (it != runs->end()) return it->second;
    return runs
        ->emplace(row, Train(*training_, SmallTwinRun("variety_" + row, row, 3)))
        .first->second;
  }

  static std::string* dir_;
  static SceneData* scene_;
  static std::vector<SceneTrainingData>* training_;
};
std::string* TrainTest::dir_ = nullptr;
SceneData* TrainTest::scene_ = nullptr;
std::vector<SceneTrainingData>* TrainTest::training_ = nullptr;

TEST_F(TrainTest, TrainsSelectsByValidationAndWritesItsFiles) {
  auto result = Train(*training_, SmallRun("basic", 2));
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->history.size(), 2u);
  for (const EpochStats& e : result->history) {
    EXPECT_TRUE(std::isfinite(e.g_total) && std::isfinite(e.d_loss));
    EXPECT_GT(e.val_ade, 0);
    EXPECT_GT(e.image, 0);  // The map terms are active.
    EXPECT_GT(e.labels, 0);
  }
  const double best =
      std::min(result->history[0].val_ade, result->history[1].val_ade);
  EXPECT_DOUBLE_EQ(result->best_val_ade, best);
  for (const char* f :
       {"best/generator.pt", "best/model.json", "best/maps/0/map.pt",
        "history.json", "loss_curves.png", "state/state.json"}) {
    EXPECT_TRUE(std::filesystem::exists(result->best_dir + "/../" + f)) << f;
  }
}

TEST_F(TrainTest, SameSeedSameModelAndResumeEqualsUninterrupted) {
  auto straight = Train(*training_, SmallRun("straight", 2));
  ASSERT_TRUE(straight.ok()) << straight.status();
  auto again = Train(*training_, SmallRun("again", 2));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(straight->history[1].val_ade, again->history[1].val_ade);
  EXPECT_EQ(straight->history[1].g_total, again->history[1].g_total);
  // One epoch, then resume to two: the same numbers as two in a row.
  TrainOptions first = SmallRun("resumed", 1);
  ASSERT_TRUE(Train(*training_, first).ok());
  TrainOptions second = SmallRun("resumed", 2);
  second.resume = true;
  auto resumed = Train(*training_, second);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  ASSERT_EQ(resumed->history.size(), 2u);
  EXPECT_DOUBLE_EQ(resumed->history[1].val_ade, straight->history[1].val_ade);
  EXPECT_DOUBLE_EQ(resumed->history[1].g_total, straight->history[1].g_total);
}

// --ema-decay: validation (and so selection) sees the averaged weights while
// training goes on with the raw ones, and a resumed run continues the
// average.
TEST_F(TrainTest, WeightAverageIsValidatedTrainingContinuesRawAndResumes) {
  auto raw = Train(*training_, SmallRun("ema_raw", 2));
  ASSERT_TRUE(raw.ok()) << raw.status();
  TrainOptions ema = SmallRun("ema", 2);
  ema.ema_decay = 0.9;
  auto averaged = Train(*training_, ema);
  ASSERT_TRUE(averaged.ok()) << averaged.status();
  // The second epoch trained the very same raw weights (the swap for
  // validation was undone exactly) ...
  EXPECT_DOUBLE_EQ(averaged->history[1].g_total, raw->history[1].g_total);
  // ... but what was validated differs.
  EXPECT_NE(averaged->history[0].val_ade, raw->history[0].val_ade);
  EXPECT_NE(averaged->history[1].val_ade, raw->history[1].val_ade);

  TrainOptions first = SmallRun("ema_resumed", 1);
  first.ema_decay = 0.9;
  ASSERT_TRUE(Train(*training_, first).ok());
  TrainOptions second = SmallRun("ema_resumed", 2);
  second.ema_decay = 0.9;
  second.resume = true;
  auto resumed = Train(*training_, second);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_DOUBLE_EQ(resumed->history[1].val_ade, averaged->history[1].val_ade);

  // A state trained without the average cannot resume with it.
  TrainOptions mixed = SmallRun("ema_raw", 3);
  mixed.ema_decay = 0.9;
  mixed.resume = true;
  auto refused = Train(*training_, mixed);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  TrainOptions bad = SmallRun("ema_bad", 1);
  bad.ema_decay = 1.0;
  EXPECT_EQ(Train(*training_, bad).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Early stopping: training ends once `patience` epochs have not improved the
// best validation ADE, and a resumed run applies the rule to its history.
TEST_F(TrainTest, PatienceStopsAfterEpochsWithoutImprovement) {
  TrainOptions options = SmallRun("patience", 8);
  options.patience = 1;
  auto result = Train(*training_, options);
  ASSERT_TRUE(result.ok()) << result.status();
  const int ran = static_cast<int>(result->history.size());
  // Whatever the curve: it stopped exactly one epoch after its last best,
  // or ran all epochs improving to the end.
  if (result->patience_stopped) {
    EXPECT_EQ(ran, result->best_epoch + 1);
    EXPECT_LT(ran, 8);
    for (int e = 0; e + 1 < ran; ++e) {  // every epoch but the last improved
      if (e > 0) {
        EXPECT_LT(result->history[e].val_ade, result->history[e - 1].val_ade);
      }
    }
    EXPECT_GE(result->history[ran - 1].val_ade, result->best_val_ade);
  } else {  // no epoch without improvement before the last
    EXPECT_EQ(ran, 8);
    EXPECT_GE(result->best_epoch, 7);
  }
  // Resuming a stopped run trains nothing more.
  options.resume = true;
  auto resumed = Train(*training_, options);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(static_cast<int>(resumed->history.size()), ran);
  EXPECT_EQ(resumed->best_epoch, result->best_epoch);
}

TEST_F(TrainTest, SavedModelPredictsLikeItsValidationAndPublishes) {
  auto result = Train(*training_, SmallRun("saved", 1));
  ASSERT_TRUE(result.ok()) << result.status();
  const Window& w = FirstTestWindow();
  auto pa = PredictFirstTestWindow(result->best_dir, 3, 3);
  auto pb = PredictFirstTestWindow(result->best_dir, 3, 3);
  ASSERT_TRUE(pa.ok()) << pa.status();
  ASSERT_TRUE(pb.ok());
  ASSERT_EQ(pa->size(), 3u);
  ASSERT_EQ((*pa)[0].size(), w.agents.size());
  EXPECT_EQ((*pa)[2][0], (*pb)[2][0]);  // Same checkpoint + seed: same samples.
  EXPECT_NE((*pa)[0][0], (*pa)[1][0]);  // Samples differ (noise).

  const std::string store_dir = *dir_ + "/store";
  auto published =
      PublishModel(result->best_dir, store_dir, {{"note", "test"}});
  ASSERT_TRUE(published.ok()) << published.status();
  auto store = store::CheckpointStore::Create({.root = store_dir});
  ASSERT_TRUE(store.ok());
  auto weights =
      (*store)->OpenVersion(store::Kind::kWeights, "", published->weights);
  ASSERT_TRUE(weights.ok()) << weights.status();
  EXPECT_EQ(weights->manifest.metadata["note"], "test");
  EXPECT_TRUE(weights->manifest.metadata.contains("model_config"));
  EXPECT_TRUE(weights->manifest.metadata.contains("source_commit"));
  ASSERT_EQ(published->maps.count("synth"), 1u);
  EXPECT_TRUE(
      (*store)
          ->OpenVersion(store::Kind::kMap, "synth", published->maps.at("synth"))
          .ok());
  // A second publication is the next version.
  auto second = PublishModel(result->best_dir, store_dir, {});
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(second->weights, published->weights + 1);
}

// A variety-trained twin (the "-20v" recipe with k = 4): validation reports
// the best-of-4 error beside the single-sample one and selects on it; the
// saved model's sample 0 is the mode (the same whatever the seed) and its
// other samples differ from it for every agent.
TEST_F(TrainTest, VarietyTwinSelectsOnBestOfKAndSamplesSpreadAroundTheMode) {
  const absl::StatusOr<TrainResult>& result = VarietyRun("sgan-p-20v");
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->history.size(), 3u);
  double best = 0;
  int best_epoch = -1;
  for (const EpochStats& e : result->history) {
    EXPECT_GT(e.val_min_ade, 0);
    EXPECT_LT(e.val_min_ade, e.val_ade);  // The best of 4 beats one sample.
    EXPECT_LE(e.val_min_fde, e.val_fde);
    if (best_epoch < 0 || e.val_min_ade < best) {
      best = e.val_min_ade;
      best_epoch = e.epoch;
    }
  }
  EXPECT_EQ(result->best_epoch, best_epoch);
  EXPECT_DOUBLE_EQ(result->best_val_min_ade, best);

  const Window& w = FirstTestWindow();
  auto pa = PredictFirstTestWindow(result->best_dir, 3, 6);
  auto pb = PredictFirstTestWindow(result->best_dir, 4, 6);
  ASSERT_TRUE(pa.ok()) << pa.status();
  ASSERT_TRUE(pb.ok()) << pb.status();
  ASSERT_EQ(pa->size(), 6u);
  for (size_t i = 0; i < w.agents.size(); ++i) {
    EXPECT_EQ((*pa)[0][i], (*pb)[0][i]) << "agent " << i;  // the mode
    EXPECT_NE((*pa)[1][i], (*pb)[1][i]) << "agent " << i;
    // Spread: the mean distance of the six final points to their mean.
    Point2 mean{0, 0};
    for (const auto& sample : *pa) mean = mean + (1.0 / 6) * sample[i].back();
    double spread = 0;
    for (const auto& sample : *pa)
      spread += Distance(sample[i].back(), mean) / 6;
    EXPECT_GT(spread, 1e-3) << "agent " << i;
  }
}

// Selecting on the label layers returns, per agent, the mode and then the
// candidates SelectOnGround ranks first on those layers, and so fewer
// points off them than the first draws; on the decoded map, the mode and
// then other candidates than the first draws.
TEST_F(TrainTest, SelectionKeepsTheModeAndTheCandidatesOnWalkableGround) {
  const int k = 4, m = 24;
  using Samples = std::vector<std::vector<predictor::Trajectory>>;
  // Every test window's samples from one loaded model, so that a model
  // drawing m candidates per window draws the same ones with or without
  // selection.
  const auto predict = [&](const std::string& row, int samples,
                           SampleSelection::Ground ground)
      -> absl::StatusOr<std::vector<Samples>> {
    SampleSelection selection;
    selection.ground = ground;
    selection.candidates = m;
    selection.data_root = *dir_ + "/data";
    ASSIGN_OR_RETURN(auto model,
                     LoadLearnedPredictor(VarietyRun(row)->best_dir, row, 1, 3,
                                          /*zero_maps=*/false, {}, selection));
    std::vector<Samples> out;
    for (const Window& w : training_->front().windows[2]) {
      std::vector<std::vector<Point2>> observed;
      for (const AgentWindow& agent : w.agents)
        observed.emplace_back(agent.pixel.begin(), agent.pixel.begin() + 10);
      ASSIGN_OR_RETURN(Samples p,
                       model->Predict(*scene_, observed, 8, samples));
      out.push_back(std::move(p));
    }
    return out;
  };
  ASSERT_TRUE(VarietyRun("sgan-p-20v").ok());
  auto candidates = predict("sgan-p-20v", m, SampleSelection::Ground::kNone);
  auto kept = predict("sgan-p-20v", k, SampleSelection::Ground::kLabels);
  ASSERT_TRUE(candidates.ok()) << candidates.status();
  ASSERT_TRUE(kept.ok()) << kept.status();

  auto spec = maps::ParseLabelSpec(scene_->spec.labels);
  ASSERT_TRUE(spec.ok()) << spec.status();
  auto layers =
      maps::BuildLabels(*spec, *dir_ + "/data",
                        cv::Size(scene_->image_width, scene_->image_height));
  ASSERT_TRUE(layers.ok()) << layers.status();
  predictor::GroundImage ground{
      layers->walkable.cols, layers->walkable.rows, {}};
  for (int r = 0; r < ground.height; ++r)
    for (int c = 0; c < ground.width; ++c)
      ground.off.push_back(layers->walkable.at<int8_t>(r, c) < 0 ? 1 : 0);

  int off_first = 0, off_kept = 0;
  for (size_t w = 0; w < candidates->size(); ++w) {
    const Samples& all = (*candidates)[w];
    ASSERT_EQ((*kept)[w].size(), static_cast<size_t>(k));
    for (size_t i = 0; i < all[0].size(); ++i) {
      std::vector<predictor::Trajectory> agent;
      for (const auto& sample : all) agent.push_back(sample[i]);
      auto order = predictor::SelectOnGround(ground, agent, k, true);
      ASSERT_TRUE(order.ok()) << order.status();
      for (int j = 0; j < k; ++j) {
        EXPECT_EQ((*kept)[w][j][i], agent[(*order)[j]])
            << "window " << w << " agent " << i << " sample " << j;
        off_kept += *predictor::CountOffGround(ground, (*kept)[w][j][i]);
        off_first += *predictor::CountOffGround(ground, agent[j]);
      }
    }
  }
  std::printf(
      "%zu windows, points off labelled walkable ground: first %d draws %d, "
      "selected of %d %d\n",
      candidates->size(), k, off_first, m, off_kept);
  EXPECT_LT(off_kept, off_first);

  // A model without maps has no map to select on.
  EXPECT_EQ(
      predict("sgan-p-20v", k, SampleSelection::Ground::kMap).status().code(),
      absl::StatusCode::kInvalidArgument);
  // On the decoded map of a model with maps: the mode first, the rest
  // drawn from the candidates, not all of them the first draws.
  ASSERT_TRUE(VarietyRun("ours-20v").ok()) << VarietyRun("ours-20v").status();
  auto ours_candidates = predict("ours-20v", m, SampleSelection::Ground::kNone);
  auto ours_kept = predict("ours-20v", k, SampleSelection::Ground::kMap);
  ASSERT_TRUE(ours_candidates.ok()) << ours_candidates.status();
  ASSERT_TRUE(ours_kept.ok()) << ours_kept.status();
  int later_draws = 0;
  for (size_t w = 0; w < ours_candidates->size(); ++w) {
    const Samples& all = (*ours_candidates)[w];
    for (size_t i = 0; i < all[0].size(); ++i) {
      EXPECT_EQ((*ours_kept)[w][0][i], all[0][i]) << "window " << w;
      for (int j = 1; j < k; ++j) {
        int found = -1;
        for (int c = 1; c < m; ++c)
          if ((*ours_kept)[w][j][i] == all[c][i]) found = c;
        EXPECT_GE(found, 1) << "window " << w << " agent " << i;
        if (found >= k) ++later_draws;
      }
    }
  }
  std::printf("decoded map: %d kept samples are later draws\n", later_draws);
  EXPECT_GT(later_draws, 0);
}

// The off-walkable loss (ModelConfig::w_off_walkable) is computed on the
// scene's label layers, logged per epoch, and weighted it lowers itself:
// the same run with a negligible weight (logged, no pull) ends with more
// of its samples' density on labelled obstacles.
TEST_F(TrainTest, OffWalkableLossIsLoggedAndWeightedLowersItself) {
  const auto run = [](const std::string& name, double weight,
                      bool random_only = false) {
    TrainOptions options = SmallTwinRun(name, "ours-20v", 2);
    options.model.w_off_walkable = weight;
    options.model.off_walkable_random_only = random_only;
    return Train(*training_, options);
  };
  auto free = run("walk_free", 1e-9);
  auto pulled = run("walk_pulled", 5000);
  ASSERT_TRUE(free.ok()) << free.status();
  ASSERT_TRUE(pulled.ok()) << pulled.status();
  const EpochStats& f = free->history.back();
  const EpochStats& p = pulled->history.back();
  std::printf(
      "off-walkable loss after 2 epochs: weight 1e-9 %.5f, weight 5000 %.5f\n",
      f.off_walkable, p.off_walkable);
  EXPECT_GT(f.off_walkable, 0);
  EXPECT_LT(p.off_walkable, f.off_walkable);
  // Without the mode the term scores the random samples only: the same
  // negligible weight, another value.
  auto random = run("walk_random", 1e-9, /*random_only=*/true);
  ASSERT_TRUE(random.ok()) << random.status();
  EXPECT_GT(random->history.back().off_walkable, 0);
  EXPECT_NE(random->history.back().off_walkable, f.off_walkable);
  // Off by default, and then not computed.
  auto off = Train(*training_, SmallRun("walk_off", 1));
  ASSERT_TRUE(off.ok()) << off.status();
  EXPECT_EQ(off->history.back().off_walkable, 0);
}

TEST_F(TrainTest, CorruptOrMismatchedCheckpointsFailCleanly) {
  auto result = Train(*training_, SmallRun("corrupt", 1));
  ASSERT_TRUE(result.ok()) << result.status();
  const std::string copy = *dir_ + "/corrupt_copy";
  std::filesystem::copy(result->best_dir, copy,
                        std::filesystem::copy_options::recursive);
  // Truncate the generator's weights.
  const std::string generator = copy + "/generator.pt";
  std::filesystem::resize_file(generator,
                               std::filesystem::file_size(generator) / 2);
  auto truncated = LoadLearnedPredictor(copy, "ours", 1, 1);
  EXPECT_FALSE(truncated.ok());
  EXPECT_NE(truncated.status().message().find("generator.pt"),
            std::string::npos)
      << truncated.status();
  // A map of another size: the scene list says 240 x 320.
  std::filesystem::copy(result->best_dir, copy + "2",
                        std::filesystem::copy_options::recursive);
  std::string json;
  {
    std::ifstream in(copy + "2/model.json");
    json.assign(std::istreambuf_iterator<char>(in), {});
  }
  const size_t at = json.find("\"height\": 240");
  ASSERT_NE(at, std::string::npos) << json;
  json.replace(at, 13, "\"height\": 200");
  std::ofstream(copy + "2/model.json") << json;
  auto mismatched = LoadLearnedPredictor(copy + "2", "ours", 1, 1);
  EXPECT_FALSE(mismatched.ok());
  EXPECT_NE(mismatched.status().message().find("map"), std::string::npos)
      << mismatched.status();
}

}  // namespace
}  // namespace dcm::trainer
