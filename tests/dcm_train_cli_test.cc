// Drives the dcm-train binary as a user would: help, one-line errors on bad
// arguments, and the synthetic scene through summary, eval and render.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "tests/testing/command.h"
#include "tests/testing/paths.h"

namespace dcm {
namespace {

using testing::BinaryPath;
using testing::CommandResult;
using testing::RunCommand;

std::string Train() { return BinaryPath("dcm-train"); }

int CountLines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

class DcmTrainCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string((std::filesystem::temp_directory_path() /
                            ("dcm_cli_test." + std::to_string(::getpid())))
                               .string());
    std::filesystem::remove_all(*dir_);
    const CommandResult r =
        RunCommand(Train() + " data synth --out " + *dir_ + "/synth --seed 3");
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  static void TearDownTestSuite() {
    std::filesystem::remove_all(*dir_);
    delete dir_;
  }
  static std::string SynthFlags() {
    return " --data-root " + *dir_ + "/synth --scene-file " + *dir_ +
           "/synth/scenes.json";
  }
  static std::string* dir_;
};
std::string* DcmTrainCliTest::dir_ = nullptr;

TEST_F(DcmTrainCliTest, HelpListsTheSubcommands) {
  const CommandResult r = RunCommand(Train() + " --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* word : {"data", "eval", "maps"}) {
    EXPECT_NE(r.out.find(word), std::string::npos) << word;
  }
  const CommandResult sub = RunCommand(Train() + " data summary --help");
  EXPECT_EQ(sub.exit_code, 0);
  EXPECT_NE(sub.out.find("--data-root"), std::string::npos);
}

TEST_F(DcmTrainCliTest, BadArgumentsExitNonZeroWithOneLineNamingTheProblem) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"", "subcommand"},
      {" data summary", "--data-root"},
      {" data summary --data-root /nonexistent/dcm", "/nonexistent/dcm"},
      {" eval" + SynthFlags() + " --model magic", "unknown model 'magic'"},
      {" eval" + SynthFlags() + " --split holiday", "unknown split 'holiday'"},
      {" data summary" + SynthFlags() + " --scenes nope",
       "unknown scene 'nope'"},
      {" data summary" + SynthFlags() + " --frobnicate", "--frobnicate"},
      {" data render" + SynthFlags() + " --out /tmp/x --label-coverage 2",
       "label-coverage"},
      {" maps background --out /tmp/x.png", "--frames DIR or --video FILE"},
  };
  for (const auto& [args, needle] : cases) {
    SCOPED_TRACE(args);
    const CommandResult r = RunCommand(Train() + args);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_EQ(CountLines(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("dcm-train: error: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
  }
}

TEST_F(DcmTrainCliTest, SummaryJsonCountsTheSyntheticScene) {
  const CommandResult r =
      RunCommand(Train() + " data summary" + SynthFlags() + " --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["scenes"].size(), 1u);
  const nlohmann::json& s = j["scenes"][0];
  EXPECT_EQ(s["name"], "synth");
  EXPECT_GT(s["windows"].get<int>(), 1000);
  EXPECT_GT(s["samples"].get<int>(), s["windows"].get<int>());
  const int split_sum = s["split_windows"]["train"].get<int>() +
                        s["split_windows"]["val"].get<int>() +
                        s["split_windows"]["test"].get<int>() +
                        s["crossing_windows"].get<int>();
  EXPECT_EQ(split_sum, s["windows"].get<int>());

  // --disjoint-splits summarises the splits training would then use: no
  // validation or test pedestrian keeps a training window, and training
  // loses samples exactly when some had one.
  const CommandResult dj = RunCommand(Train() + " data summary" + SynthFlags() +
                                      " --disjoint-splits --json -");
  ASSERT_EQ(dj.exit_code, 0) << dj.err;
  const nlohmann::json dj_json = nlohmann::json::parse(dj.out);
  const nlohmann::json& d = dj_json["scenes"][0];
  EXPECT_EQ(d["val_pedestrians_in_train"], 0);
  EXPECT_EQ(d["test_pedestrians_in_train"], 0);
  const int shared = s["val_pedestrians_in_train"].get<int>() +
                     s["test_pedestrians_in_train"].get<int>();
  const int removed = s["split_samples"]["train"].get<int>() -
                      d["split_samples"]["train"].get<int>();
  EXPECT_GE(removed, 0);
  EXPECT_EQ(removed > 0, shared > 0) << "shared " << shared;
  EXPECT_EQ(d["split_samples"]["val"], s["split_samples"]["val"]);
  EXPECT_EQ(d["split_samples"]["test"], s["split_samples"]["test"]);
  // The shared pedestrians leave training (one may be in both val and test).
  const int train_before = s["split_pedestrians"]["train"].get<int>();
  const int train_after = d["split_pedestrians"]["train"].get<int>();
  EXPECT_GE(train_after, train_before - shared);
  const bool lost_pedestrians = train_after < train_before;
  EXPECT_EQ(lost_pedestrians, shared > 0);
}

TEST_F(DcmTrainCliTest, EvalWritesTheTableAndJsonForEveryModel) {
  const std::string json_path = *dir_ + "/eval.json";
  const std::string md_path = *dir_ + "/eval.md";
  const CommandResult r = RunCommand(Train() + " eval" + SynthFlags() +
                                     " --model linear,cv --json " + json_path +
                                     " --markdown " + md_path);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("Average"), std::string::npos) << r.out;
  std::ifstream in(json_path);
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["models"].size(), 2u);
  for (const auto& m : j["models"]) {
    const auto& px = m["scenes"]["synth"]["pixels"];
    EXPECT_GT(px["agents"].get<int>(), 100);
    EXPECT_GT(px["ade"].get<double>(), 0.0);
    EXPECT_GT(px["fde"].get<double>(), px["ade"].get<double>());
    EXPECT_GT(m["scenes"]["synth"]["metres"]["ade"].get<double>(), 0.0);
    EXPECT_EQ(m["average"]["pixels"]["ade"],
              px["ade"]);  // One scene: average = scene.
  }
  // 20 px per metre in the synthetic scene: pixel errors are 20x metre errors.
  const auto& cv = j["models"][1]["scenes"]["synth"];
  EXPECT_NEAR(
      cv["pixels"]["ade"].get<double>() / cv["metres"]["ade"].get<double>(),
      20.0, 0.5);
  std::ifstream md(md_path);
  const std::string table((std::istreambuf_iterator<char>(md)),
                          std::istreambuf_iterator<char>());
  EXPECT_NE(table.find("| synth |"), std::string::npos) << table;
}

// `eval --samples K` adds the sample metrics (docs/metrics.md) to the JSON
// and the Markdown. Constant velocity returns one sample whatever K is: its
// best-of-K is its single sample, its spread 0, and its KDE degenerate.
TEST_F(DcmTrainCliTest, EvalWithSamplesWritesTheSampleMetrics) {
  const std::string json_path = *dir_ + "/eval_samples.json";
  const std::string md_path = *dir_ + "/eval_samples.md";
  const CommandResult r =
      RunCommand(Train() + " eval" + SynthFlags() + " --model cv --samples 3" +
                 " --json " + json_path + " --markdown " + md_path);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(json_path);
  const nlohmann::json j = nlohmann::json::parse(in);
  const nlohmann::json& m = j["models"][0];
  EXPECT_EQ(m["num_samples"], 3);
  EXPECT_EQ(m["collision_distance_m"], 0.1);
  const nlohmann::json& scene = m["scenes"]["synth"];
  const nlohmann::json& s = scene["samples"];
  EXPECT_EQ(s["k_min"], 1);
  EXPECT_EQ(s["k_max"], 1);
  EXPECT_EQ(s["agents"], scene["pixels"]["agents"]);
  for (const char* unit : {"pixels", "metres"}) {
    const nlohmann::json& u = s[unit];
    for (const char* rule :
         {"min_per_agent", "min_per_window", "single_sample"}) {
      EXPECT_NEAR(u[rule]["ade"].get<double>(),
                  scene[unit]["ade"].get<double>(), 1e-9)
          << unit << " " << rule;
      EXPECT_NEAR(u[rule]["fde"].get<double>(),
                  scene[unit]["fde"].get<double>(), 1e-9)
          << unit << " " << rule;
    }
    EXPECT_EQ(u["spread"].get<double>(), 0.0) << unit;
    EXPECT_TRUE(u["kde_nll"].is_null()) << unit;
    EXPECT_EQ(u["kde_nll_floored"].get<double>(), 20.0) << unit;
    EXPECT_EQ(u["kde_degenerate_agents"], s["agents"]) << unit;
  }
  // The synthetic pedestrians walk on walkable ground (synth/behaviour_test:
  // >= 99% of their points) and stay inside the image.
  const double truth_off = s["non_walkable"]["truth"].get<double>();
  const double cv_off = s["non_walkable"]["predicted"].get<double>();
  EXPECT_GE(truth_off, 0.0);
  EXPECT_LT(truth_off, 0.02);
  EXPECT_GE(cv_off, 0.0);
  EXPECT_LE(cv_off, 1.0);
  EXPECT_EQ(s["outside_image"]["truth"].get<double>(), 0.0);
  // Nothing is outside, so off walkable ground = non-walkable.
  EXPECT_EQ(s["off_walkable"]["truth"].get<double>(), truth_off);
  ASSERT_EQ(s["masks"].size(), 1u);
  EXPECT_EQ(s["masks"][0]["mask"], "synth/walkable.png");
  const nlohmann::json& truth_classes = s["masks"][0]["truth"]["class_shares"];
  EXPECT_NEAR(truth_classes.value("0", 0.0), truth_off, 1e-12);
  // Truth and prediction count 8 points per agent (one sample each).
  EXPECT_EQ(s["masks"][0]["truth"]["points"].get<int64_t>(),
            8 * s["agents"].get<int64_t>());
  EXPECT_EQ(s["masks"][0]["predicted"]["points"],
            s["masks"][0]["truth"]["points"]);
  // Collision shares over the same (sample, pair) combinations.
  const nlohmann::json& counts = s["collision_counts"];
  EXPECT_GT(counts["truth"]["pairs"].get<int64_t>(), 0);
  EXPECT_EQ(counts["predicted"]["pairs"], counts["truth"]["pairs"]);
  for (const char* who : {"predicted", "truth"}) {
    const double share = s["collisions"][who].get<double>();
    EXPECT_GE(share, 0.0) << who;
    EXPECT_LE(share, 1.0) << who;
  }
  // One scene: the average row is the scene.
  EXPECT_EQ(m["average"]["samples"]["non_walkable"], s["non_walkable"]);
  std::ifstream md(md_path);
  const std::string table((std::istreambuf_iterator<char>(md)),
                          std::istreambuf_iterator<char>());
  EXPECT_NE(table.find("best of 3 per agent"), std::string::npos) << table;
  EXPECT_NE(table.find("Sample metrics in pixels"), std::string::npos) << table;
  EXPECT_NE(table.find("Sample metrics in metres"), std::string::npos) << table;
  EXPECT_NE(table.find("| cv | synth | 1 |"), std::string::npos) << table;
  EXPECT_NE(table.find("| non-walkable | outside image | off walkable | "
                       "collisions |"),
            std::string::npos)
      << table;
}

TEST_F(DcmTrainCliTest, RenderWritesTracksAndLabelPictures) {
  const std::string out = *dir_ + "/render";
  const CommandResult r =
      RunCommand(Train() + " data render" + SynthFlags() + " --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const cv::Mat reference = cv::imread(*dir_ + "/synth/synth/reference.png");
  ASSERT_FALSE(reference.empty());
  for (const char* name :
       {"synth_tracks.png", "synth_walkable.png", "synth_obstacle.png"}) {
    const cv::Mat image = cv::imread(out + "/" + name);
    ASSERT_FALSE(image.empty()) << name;
    EXPECT_EQ(image.size(), reference.size()) << name;
  }
}

TEST_F(DcmTrainCliTest, MalformedAnnotationIsRefusedWithFileAndLine) {
  const std::string copy = *dir_ + "/broken";
  std::filesystem::remove_all(copy);
  std::filesystem::copy(*dir_ + "/synth", copy,
                        std::filesystem::copy_options::recursive);
  const std::string obsmat = copy + "/synth/obsmat.txt";
  std::vector<std::string> lines;
  {
    std::ifstream in(obsmat);
    for (std::string line; std::getline(in, line);) lines.push_back(line);
  }
  ASSERT_GT(lines.size(), 10u);
  lines[4] = "  1.0 2.0 not-a-number 0 0 0 0 0";
  {
    std::ofstream out(obsmat);
    for (const std::string& line : lines) out << line << "\n";
  }
  const CommandResult r =
      RunCommand(Train() + " data summary --data-root " + copy +
                 " --scene-file " + copy + "/scenes.json");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("obsmat.txt:5: not a finite number: 'not-a-number'"),
            std::string::npos)
      << r.err;
}

// The training-recipe flags reach the saved model's configuration, and
// results.json holds the selected model's per-scene validation errors beside
// constant velocity's (the numbers settings are chosen by).
TEST_F(DcmTrainCliTest, TrainRecipeFlagsAndValidationResults) {
  const std::string out = *dir_ + "/recipe";
  const CommandResult r = RunCommand(
      Train() + " train" + SynthFlags() + " --row sgan --epochs 1 --out " +
      out + " --traj-loss ade --w-traj 2 --w-score 0.5 --ema-decay 0.9" +
      " --best-of 2 --val-samples 1 --map-predictor-grad 0.5 --patch-size 12" +
      " --patch-stride 2");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream model_json(out + "/best/model.json");
  const nlohmann::json model = nlohmann::json::parse(model_json);
  const nlohmann::json& config = model["config"];
  EXPECT_EQ(config["traj_loss_ade"], true) << model.dump();
  EXPECT_EQ(config["w_traj"], 2.0);
  EXPECT_EQ(config["w_score"], 0.5);
  EXPECT_EQ(config["map_predictor_grad"], 0.5);
  EXPECT_EQ(config["patch_size"], 12);
  EXPECT_EQ(config["patch_stride"], 2);

  std::ifstream results_json(out + "/results.json");
  const nlohmann::json results = nlohmann::json::parse(results_json);
  const nlohmann::json& val = results["validation"]["models"];
  ASSERT_EQ(val.size(), 2u) << results.dump();
  EXPECT_EQ(val[0]["model"], "cv");
  EXPECT_EQ(val[0]["split"], "val");
  EXPECT_EQ(val[1]["model"], "sgan");
  // CV's validation numbers are what `eval --split val` reports.
  const std::string eval_json = *dir_ + "/eval_val.json";
  const CommandResult e = RunCommand(Train() + " eval" + SynthFlags() +
                                     " --model cv --split val --json " +
                                     eval_json);
  ASSERT_EQ(e.exit_code, 0) << e.err;
  std::ifstream eval_in(eval_json);
  const nlohmann::json cv = nlohmann::json::parse(eval_in)["models"][0];
  EXPECT_EQ(val[0]["scenes"]["synth"]["pixels"]["ade"],
            cv["scenes"]["synth"]["pixels"]["ade"]);
  EXPECT_GT(val[1]["scenes"]["synth"]["pixels"]["ade"].get<double>(), 0.0);

  const CommandResult bad = RunCommand(Train() + " train" + SynthFlags() +
                                       " --row sgan --out " + out +
                                       "_bad --traj-loss l1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.err.find("--traj-loss"), std::string::npos) << bad.err;
  const CommandResult share = RunCommand(
      Train() + " train" + SynthFlags() + " --row ours --out " + out +
      "_share --map-predictor-grad 1.5");
  EXPECT_NE(share.exit_code, 0);
  EXPECT_NE(share.err.find("--map-predictor-grad"), std::string::npos)
      << share.err;
}

// `eval --checkpoint` evaluates a trained run's best model exactly as the
// train command did (its first evaluation, the test split, same seed:
// `--seed` is the run's), and `--zero-maps` evaluates it with the maps'
// content removed.
TEST_F(DcmTrainCliTest, EvalCheckpointMatchesTrainAndZeroMapsChangesIt) {
  const std::string out = *dir_ + "/ours1";
  const CommandResult r = RunCommand(
      Train() + " train" + SynthFlags() + " --row ours --epochs 1 --out " +
      out +
      " --resnet-width 8 --aux-patches 1 --best-of 2 --val-samples 1 --seed 2");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream results_json(out + "/results.json");
  const nlohmann::json trained =
      nlohmann::json::parse(results_json)["single"]["models"][1];

  auto eval = [&](const std::string& flags) {
    const std::string json = *dir_ + "/ours1_eval.json";
    std::filesystem::remove(json);
    const CommandResult e =
        RunCommand(Train() + " eval" + SynthFlags() + flags +
                   " --json " + json);
    EXPECT_EQ(e.exit_code, 0) << e.err;
    std::ifstream in(json);
    return nlohmann::json::parse(in)["models"];
  };
  const nlohmann::json plain = eval(" --checkpoint " + out + "/best --seed 2");
  ASSERT_EQ(plain.size(), 1u) << plain.dump();  // no baseline without --model
  EXPECT_EQ(plain[0]["model"], "ours1");
  EXPECT_EQ(plain[0]["scenes"]["synth"]["pixels"]["ade"],
            trained["scenes"]["synth"]["pixels"]["ade"]);
  // Other noise draws, other (close) errors.
  const nlohmann::json seed1 = eval(" --checkpoint " + out + "/best");
  EXPECT_NE(seed1[0]["scenes"]["synth"]["pixels"]["ade"],
            plain[0]["scenes"]["synth"]["pixels"]["ade"]);

  const nlohmann::json zeroed =
      eval(" --model cv --checkpoint " + out + "/best --zero-maps --seed 2");
  ASSERT_EQ(zeroed.size(), 2u) << zeroed.dump();
  EXPECT_EQ(zeroed[1]["model"], "ours1-zero-maps");
  EXPECT_NE(zeroed[1]["scenes"]["synth"]["pixels"]["ade"],
            plain[0]["scenes"]["synth"]["pixels"]["ade"]);

  // Samples kept on walkable ground, named by their ground; --plots draws
  // one sample for six windows and all of them for three.
  const std::string plots = *dir_ + "/ours1_plots";
  const nlohmann::json selected =
      eval(" --checkpoint " + out + "/best --seed 2 --samples 4 --select-on "
           "map --select-candidates 12 --plots " + plots);
  ASSERT_EQ(selected.size(), 1u) << selected.dump();
  EXPECT_EQ(selected[0]["model"], "ours1-on-map");
  EXPECT_TRUE(std::filesystem::exists(plots + "/synth_ours1-on-map_examples.png"));
  EXPECT_TRUE(std::filesystem::exists(plots + "/synth_ours1-on-map_samples.png"));
  const nlohmann::json oracle =
      eval(" --checkpoint " + out + "/best --seed 2 --samples 4 --select-on "
           "labels --select-label-coverage 1 --select-label-margin 0");
  EXPECT_EQ(oracle[0]["model"], "ours1-on-labels-coverage-1-margin-0");

  const CommandResult missing = RunCommand(
      Train() + " eval" + SynthFlags() + " --checkpoint " + *dir_ + "/nope");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.err.find("nope"), std::string::npos) << missing.err;
}

// `experiment --quick` with a short row list: the table (test and
// validation splits) and table1.json with what training did per row.
TEST_F(DcmTrainCliTest, QuickExperimentWritesTablesAndPerRowTraining) {
  const std::string out = *dir_ + "/experiment";
  const CommandResult r = RunCommand(
      Train() + " experiment --quick --rows linear,cv,sgan --best-of 2 --out " +
      out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream md(out + "/table1.md");
  const std::string table((std::istreambuf_iterator<char>(md)),
                          std::istreambuf_iterator<char>());
  EXPECT_NE(table.find("validation split"), std::string::npos) << table;
  std::ifstream in(out + "/table1.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  for (const char* split : {"single", "best_of", "validation"}) {
    ASSERT_EQ(j[split]["models"].size(), 3u) << split;
    EXPECT_EQ(j[split]["models"][2]["model"], "sgan") << split;
  }
  EXPECT_EQ(j["validation"]["models"][1]["split"], "val");
  EXPECT_EQ(j["single"]["models"][1]["split"], "test");
  const nlohmann::json& sgan = j["training"]["sgan"];
  EXPECT_EQ(sgan["epochs_run"], 3) << j["training"].dump();  // --quick: 3
  EXPECT_GE(sgan["best_epoch"].get<int>(), 1);
  EXPECT_LE(sgan["best_epoch"].get<int>(), 3);
  EXPECT_GT(sgan["best_val_ade_px"].get<double>(), 0.0);
  EXPECT_FALSE(j["training"].contains("cv"));
}

// `experiment --protocol loo` on one test scene with a tiny learned row:
// the table holds constant velocity (the data README's figures) and the
// row with its uploaded map and with that map zeroed (real data; skipped
// without it).
TEST_F(DcmTrainCliTest, LooExperimentTablesTheUnseenSceneUploadedAndZeroed) {
  const std::string images = testing::EthUcyRoot();
  const std::string loo =
      testing::EnvOr("DCM_ETHUCY_LOO_ROOT", (images + "/../ethucy_loo").c_str());
  if (!std::filesystem::exists(loo + "/hotel/test") ||
      !std::filesystem::exists(images + "/eth/H.txt")) {
    GTEST_SKIP() << "no leave-one-scene-out data at " << loo;
  }
  const std::string out = *dir_ + "/loo_experiment";
  const CommandResult r = RunCommand(
      Train() + " experiment --protocol loo --data-root " + loo +
      " --image-root " + images +
      " --scenes hotel --rows cv,ours-20v --epochs 1 --windows-per-epoch 8"
      " --batch-size 8 --resnet-width 8 --aux-patches 1 --best-k 2"
      " --best-of 2 --val-samples 1 --select-best-of 0 --threads 1 --out " +
      out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(out + "/loo_table.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["protocol"], "loo");
  const nlohmann::json& models = j["best_of"]["models"];
  ASSERT_EQ(models.size(), 3u) << models.dump().substr(0, 400);
  EXPECT_EQ(models[0]["model"], "cv");
  EXPECT_EQ(models[1]["model"], "ours-20v");
  EXPECT_EQ(models[2]["model"], "ours-20v-zero-maps");
  for (const nlohmann::json& m : models) {
    ASSERT_EQ(m["scenes"].size(), 1u) << m["model"];
    EXPECT_TRUE(m["scenes"].contains("hotel")) << m["scenes"].dump().substr(0, 200);
  }
  // The data README's constant velocity on hotel, metres.
  const nlohmann::json& cv = j["single"]["models"][0]["scenes"]["hotel"]["metres"];
  EXPECT_NEAR(cv["ade"].get<double>(), 0.323, 5e-4);
  EXPECT_NEAR(cv["fde"].get<double>(), 0.617, 5e-4);
  EXPECT_EQ(j["training"]["ours-20v"]["hotel"]["epochs_run"], 1);
  EXPECT_TRUE(std::filesystem::exists(out + "/runs/ours-20v/hotel-s1/best"));
  std::ifstream md(out + "/loo_table.md");
  const std::string table((std::istreambuf_iterator<char>(md)),
                          std::istreambuf_iterator<char>());
  EXPECT_NE(table.find("hotel"), std::string::npos) << table;
}

TEST_F(DcmTrainCliTest, SameSeedGivesTheSameBytes) {
  const std::string again = *dir_ + "/again";
  const CommandResult r =
      RunCommand(Train() + " data synth --out " + again + " --seed 3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* f :
       {"synth/obsmat.txt", "synth/H.txt", "synth/reference.png",
        "synth/walkable.png", "synth/map.png", "scenes.json"}) {
    std::ifstream a(*dir_ + "/synth/" + f, std::ios::binary),
        b(again + "/" + f, std::ios::binary);
    const std::string sa((std::istreambuf_iterator<char>(a)),
                         std::istreambuf_iterator<char>());
    const std::string sb((std::istreambuf_iterator<char>(b)),
                         std::istreambuf_iterator<char>());
    EXPECT_FALSE(sa.empty()) << f;
    EXPECT_EQ(sa, sb) << f;
  }
}

}  // namespace
}  // namespace dcm

namespace dcm {
namespace {

TEST(DcmBenchCliTest, HelpWorksAndBadArgumentsGiveOneLine) {
  const testing::CommandResult help =
      testing::RunCommand(testing::BinaryPath("dcm-bench") + " model --help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--threads"), std::string::npos);
  const testing::CommandResult bad = testing::RunCommand(
      testing::BinaryPath("dcm-bench") + " model --train-steps 0");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_EQ(bad.err.rfind("dcm-bench: error: ", 0), 0u) << bad.err;
  EXPECT_EQ(std::count(bad.err.begin(), bad.err.end(), '\n'), 1) << bad.err;
}

}  // namespace
}  // namespace dcm
