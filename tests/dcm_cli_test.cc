// End-to-end tests of the `dcm` CLI against a real dcm-server on 127.0.0.1,
// on a store holding an untrained tiny model published by dcm-test-publish
// (scene "synth", 96x128 px, 12 px/m). The server requires an admin token.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "bench/server_process.h"
#include "tests/testing/command.h"

namespace dcm::testing {
namespace {

namespace fs = std::filesystem;
using dcm::bench::ServerProcess;

constexpr int kObsLen = 10;   // the default ModelConfig
constexpr int kPredLen = 8;
constexpr char kToken[] = "cli-test-token";

class DcmCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "dcm_cli_test_XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    store_ = dir_ + "/store";
    model_ = dir_ + "/model";
    const CommandResult published =
        RunCommand(BinaryPath("dcm-test-publish") + " --store " + store_ +
                   " --model-dir " + model_ + " --scene synth:96x128:12");
    ASSERT_EQ(published.exit_code, 0) << published.err;
    auto server = ServerProcess::Start(
        {.binary = BinaryPath("dcm-server"),
         .store = store_,
         .log_prefix = dir_ + "/server",
         .flags = {"--admin-token", kToken, "--log-level", "warn"}});
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
  }

  void TearDown() override {
    server_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // Runs `dcm --address <server> <args>`.
  CommandResult Dcm(const std::string& args) {
    return RunCommand(BinaryPath("dcm") + " --address " + server_->address() +
                      " " + args);
  }
  CommandResult Admin(const std::string& args) {
    return Dcm(std::string("--token ") + kToken + " " + args);
  }

  // A CSV of `agents` agents with `points` points each, inside the scene.
  std::string WriteCsv(int agents, int points, const std::string& name = "t.csv") {
    const std::string path = dir_ + "/" + name;
    std::ofstream out(path);
    out << "agent_id,x,y\n";
    for (int t = 0; t < points; ++t) {
      for (int a = 0; a < agents; ++a) {
        out << "p" << a << "," << 20 + 3 * t + 10 * a << "," << 30 + 2 * t + 5 * a
            << "\n";
      }
    }
    return path;
  }

  // Lines of a predict table that are data rows.
  static int DataRows(const std::string& out) {
    std::istringstream in(out);
    std::string line;
    int rows = 0;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#' || line.rfind("agent", 0) == 0) continue;
      ++rows;
    }
    return rows;
  }

  std::string dir_, store_, model_;
  std::unique_ptr<ServerProcess> server_;
};

TEST_F(DcmCliTest, PredictFromCsvPrintsOnePointPerStepSampleAndAgent) {
  const CommandResult r =
      Dcm("predict --scene synth --tracks " + WriteCsv(2, kObsLen) + " --samples 3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(DataRows(r.out), 2 * 3 * kPredLen) << r.out;
  EXPECT_NE(r.out.find("weights v1  map v1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("p1 "), std::string::npos) << r.out;
}

TEST_F(DcmCliTest, PredictJsonHasTheRequestedShape) {
  const std::string json = dir_ + "/t.json";
  {
    nlohmann::json j;
    j["agents"] = nlohmann::json::array();
    for (int a = 0; a < 3; ++a) {
      nlohmann::json obs = nlohmann::json::array();
      for (int t = 0; t < kObsLen; ++t) obs.push_back({40 + 2 * t, 20 + a * 15 + t});
      j["agents"].push_back({{"id", a}, {"observed", obs}});
    }
    std::ofstream(json) << j.dump();
  }
  const CommandResult r =
      Dcm("predict --scene synth --tracks " + json + " --samples 2 --seed 5 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json out = nlohmann::json::parse(r.out);
  ASSERT_EQ(out["agents"].size(), 3u) << r.out;
  EXPECT_EQ(out["agents"][2]["id"], "2");
  ASSERT_EQ(out["agents"][0]["samples"].size(), 2u);
  EXPECT_EQ(out["agents"][0]["samples"][1]["points"].size(),
            static_cast<size_t>(kPredLen));
  EXPECT_EQ(out["predictor"], "deep-context-maps");
  // The same seed gives the same prediction.
  const CommandResult again =
      Dcm("predict --scene synth --tracks " + json + " --samples 2 --seed 5 --json");
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_EQ(nlohmann::json::parse(again.out)["agents"], out["agents"]);
  // Kept on walkable ground: two of 30 draws per agent.
  const CommandResult kept = Dcm("predict --scene synth --tracks " + json +
                                 " --samples 2 --seed 5 --walkable-candidates 30 --json");
  ASSERT_EQ(kept.exit_code, 0) << kept.err;
  const nlohmann::json kept_out = nlohmann::json::parse(kept.out);
  ASSERT_EQ(kept_out["agents"].size(), 3u) << kept.out;
  EXPECT_EQ(kept_out["agents"][0]["samples"].size(), 2u);
}

TEST_F(DcmCliTest, PngDrawsPredictionsOverTheImage) {
  const std::string image = dir_ + "/scene.png";
  ASSERT_TRUE(cv::imwrite(image, cv::Mat(96, 128, CV_8UC3, cv::Scalar(128, 128, 128))));
  const std::string png = dir_ + "/out.png";
  const CommandResult r = Dcm("predict --scene synth --tracks " + WriteCsv(2, kObsLen) +
                              " --samples 4 --png " + png + " --image " + image);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const cv::Mat drawn = cv::imread(png, cv::IMREAD_COLOR);
  ASSERT_FALSE(drawn.empty()) << png;
  EXPECT_EQ(drawn.rows, 96);
  EXPECT_EQ(drawn.cols, 128);
  int blue = 0, green = 0;
  for (int y = 0; y < drawn.rows; ++y) {
    for (int x = 0; x < drawn.cols; ++x) {
      const cv::Vec3b p = drawn.at<cv::Vec3b>(y, x);  // BGR
      blue += p[0] > 200 && p[1] < 120 && p[2] < 60;
      green += p[1] > 170 && p[0] < 90 && p[2] < 90;
    }
  }
  EXPECT_GT(blue, 10) << "observed tracks are drawn in blue";
  EXPECT_GT(green, 10) << "samples are drawn in green";
}

TEST_F(DcmCliTest, BadInputExitsOneWithTheCodeName) {
  const CommandResult short_tracks =
      Dcm("predict --scene synth --tracks " + WriteCsv(1, 3));
  EXPECT_EQ(short_tracks.exit_code, 1);
  EXPECT_NE(short_tracks.err.find("dcm: predict: INVALID_ARGUMENT: "), std::string::npos)
      << short_tracks.err;
  EXPECT_EQ(std::count(short_tracks.err.begin(), short_tracks.err.end(), '\n'), 1)
      << short_tracks.err;
  const CommandResult unknown =
      Dcm("predict --scene nowhere --tracks " + WriteCsv(1, kObsLen));
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_NE(unknown.err.find("NOT_FOUND"), std::string::npos) << unknown.err;
  const CommandResult too_many_samples = Dcm(
      "predict --scene synth --tracks " + WriteCsv(1, kObsLen) + " --samples 100000");
  EXPECT_EQ(too_many_samples.exit_code, 1);
  EXPECT_NE(too_many_samples.err.find("INVALID_ARGUMENT"), std::string::npos)
      << too_many_samples.err;
  const CommandResult too_many_candidates =
      Dcm("predict --scene synth --tracks " + WriteCsv(1, kObsLen) +
          " --walkable-candidates 1000");
  EXPECT_EQ(too_many_candidates.exit_code, 1);
  EXPECT_NE(too_many_candidates.err.find("INVALID_ARGUMENT: walkable_candidates: "),
            std::string::npos)
      << too_many_candidates.err;
}

TEST_F(DcmCliTest, UsageAndLocalFileErrorsExitTwo) {
  EXPECT_EQ(Dcm("predict --scene synth").exit_code, 2);
  EXPECT_EQ(Dcm("frobnicate").exit_code, 2);
  const std::string bad = dir_ + "/bad.csv";
  std::ofstream(bad) << "a,1,2\na,1\n";
  const CommandResult r = Dcm("predict --scene synth --tracks " + bad);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bad.csv:2"), std::string::npos) << r.err;
  EXPECT_EQ(Dcm("predict --scene synth --tracks " + WriteCsv(1, kObsLen) +
                " --units furlongs")
                .exit_code,
            2);
}

TEST_F(DcmCliTest, AdminCallsNeedTheToken) {
  const CommandResult without = Dcm("scenes");
  EXPECT_EQ(without.exit_code, 1);
  EXPECT_NE(without.err.find("UNAUTHENTICATED"), std::string::npos) << without.err;
  const CommandResult with = Admin("scenes");
  ASSERT_EQ(with.exit_code, 0) << with.err;
  EXPECT_NE(with.out.find("synth"), std::string::npos) << with.out;
  EXPECT_NE(with.out.find("serving"), std::string::npos) << with.out;
  const std::string token_file = dir_ + "/token";
  std::ofstream(token_file) << kToken << "\n";
  EXPECT_EQ(Dcm("--token-file " + token_file + " scenes").exit_code, 0);
}

TEST_F(DcmCliTest, VersionsPinAndRollback) {
  const CommandResult republished = RunCommand(
      BinaryPath("dcm-test-publish") + " --store " + store_ + " --republish " + model_);
  ASSERT_EQ(republished.exit_code, 0) << republished.err;
  const CommandResult reload = Admin("reload");
  ASSERT_EQ(reload.exit_code, 0) << reload.err;

  const CommandResult versions = Admin("versions --scene synth");
  ASSERT_EQ(versions.exit_code, 0) << versions.err;
  // Header + weights v1, v2 + maps/synth v1, v2.
  EXPECT_NE(versions.out.find("maps/synth"), std::string::npos) << versions.out;
  int map_rows = 0;
  std::istringstream in(versions.out);
  for (std::string line; std::getline(in, line);) map_rows += line.rfind("maps/synth", 0) == 0;
  EXPECT_EQ(map_rows, 2) << versions.out;

  const std::string csv = WriteCsv(1, kObsLen);
  const auto served_map = [&]() {
    const CommandResult r = Dcm("predict --scene synth --json --tracks " + csv);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    // Proto3 JSON prints int64 fields as strings.
    return r.exit_code == 0
               ? std::stoll(nlohmann::json::parse(r.out)["map_version"].get<std::string>())
               : -1;
  };
  EXPECT_EQ(served_map(), 2);

  const CommandResult pin = Admin("pin --scene synth --version 1");
  ASSERT_EQ(pin.exit_code, 0) << pin.err;
  EXPECT_NE(pin.out.find("pinned to map v1"), std::string::npos) << pin.out;
  EXPECT_EQ(served_map(), 1);

  const CommandResult unpin = Admin("pin --scene synth --version 0");
  ASSERT_EQ(unpin.exit_code, 0) << unpin.err;
  EXPECT_NE(unpin.out.find("unpinned, serving map v2"), std::string::npos) << unpin.out;
  EXPECT_EQ(served_map(), 2);

  const CommandResult rollback = Admin("rollback --scene synth");
  ASSERT_EQ(rollback.exit_code, 0) << rollback.err;
  EXPECT_NE(rollback.out.find("serving map v1"), std::string::npos) << rollback.out;
  EXPECT_EQ(served_map(), 1);

  const CommandResult missing = Admin("pin --scene synth --version 9");
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("NOT_FOUND"), std::string::npos) << missing.err;
}

TEST_F(DcmCliTest, HealthStatusAndMetrics) {
  const CommandResult health = Dcm("health");
  EXPECT_EQ(health.exit_code, 0) << health.err;
  EXPECT_EQ(health.out, "SERVING\n");
  const CommandResult scene = Dcm("health --service scene/synth");
  EXPECT_EQ(scene.exit_code, 0) << scene.err;
  EXPECT_EQ(scene.out, "SERVING\n");
  EXPECT_NE(Dcm("health --service scene/nowhere").exit_code, 0);

  ASSERT_EQ(Dcm("predict --scene synth --tracks " + WriteCsv(1, kObsLen)).exit_code, 0);
  const CommandResult status = Dcm("status");
  ASSERT_EQ(status.exit_code, 0) << status.err;
  EXPECT_NE(status.out.find("obs_len 10, pred_len 8"), std::string::npos) << status.out;
  EXPECT_NE(status.out.find("OK="), std::string::npos) << status.out;

  const CommandResult metrics =
      Dcm("metrics --metrics-address " + server_->metrics_address());
  ASSERT_EQ(metrics.exit_code, 0) << metrics.err;
  EXPECT_NE(metrics.out.find("dcm_requests_total"), std::string::npos);
  EXPECT_NE(metrics.out.find("# TYPE"), std::string::npos);
  const CommandResult no_metrics = Dcm("metrics --metrics-address 127.0.0.1:1");
  EXPECT_EQ(no_metrics.exit_code, 1);
  EXPECT_NE(no_metrics.err.find("UNAVAILABLE"), std::string::npos) << no_metrics.err;
}

}  // namespace
}  // namespace dcm::testing
