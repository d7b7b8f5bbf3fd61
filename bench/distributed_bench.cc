#include "bench/distributed_bench.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "bench/histogram.h"
#include "common/file.h"
#include "common/status.h"

namespace dcm::bench {
namespace {

struct Run {
  int ranks = 1;
  int repetition = 0;
  std::vector<double> epoch_seconds;
  double median = 0;
  int64_t windows = 0;
  double load_before = 0, load_after = 0;
  double wall_seconds = 0;
};

double LoadAverage() {
  std::ifstream in("/proc/loadavg");
  double load = 0;
  in >> load;
  return load;
}

// Runs `command` with its output appended to `log`; OK iff it exits 0.
absl::Status Shell(const std::string& command, const std::string& log) {
  const int status =
      std::system((command + " >>" + log + " 2>&1").c_str());
  if (status != 0) {
    return absl::InternalError(absl::StrCat("`", command, "` failed (status ",
                                            status, "); see ", log));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> DcmTrainPath() {
  char self[4096];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof(self) - 1);
  if (n <= 0) return absl::InternalError("cannot find this executable");
  self[n] = '\0';
  const auto path = std::filesystem::path(self).parent_path() / "dcm-train";
  if (!std::filesystem::exists(path)) {
    return absl::NotFoundError(
        absl::StrCat(path.string(), " not found (build dcm-train)"));
  }
  return path.string();
}

}  // namespace

absl::Status RunDistributedBench(const DistributedBenchOptions& options) {
  if (options.epochs < 1 || options.repetitions < 1 || options.ranks.empty()) {
    return absl::InvalidArgumentError(
        "--epochs, --repetitions and --ranks must be positive");
  }
  ASSIGN_OR_RETURN(const std::string train, DcmTrainPath());
  std::filesystem::remove_all(options.work_dir);
  RETURN_IF_ERROR(MakeDirectories(options.work_dir));
  const std::string log = options.work_dir + "/log.txt";

  // The workload: the real scenes, or five synthetic ones of about the same
  // size (2,250 training windows against the real 2,144).
  std::string scenes;
  std::string workload;
  if (std::filesystem::is_directory(options.data_root)) {
    scenes = absl::StrCat("--data-root ", options.data_root);
    workload = absl::StrCat("the five real ETH/UCY scenes (", options.data_root,
                            ")");
  } else {
    const std::string root = options.work_dir + "/synth";
    for (int s = 1; s <= 5; ++s) {
      RETURN_IF_ERROR(Shell(
          absl::StrCat(train, " data synth --out ", root, " --name synth_", s,
                       " --seed ", s, " --frames 800"),
          log));
    }
    scenes = absl::StrCat("--data-root ", root, " --scene-file ", root,
                          "/scenes.json");
    workload = "five synthetic scenes (800 frames each)";
  }

  std::vector<Run> runs;
  for (int rep = 0; rep < options.repetitions; ++rep) {
    for (int ranks : options.ranks) {
      Run run;
      run.ranks = ranks;
      run.repetition = rep;
      const std::string out =
          absl::StrCat(options.work_dir, "/run_", ranks, "_", rep);
      const std::string command = absl::StrCat(
          train, " train ", scenes, " --row ", options.row, " --epochs ",
          options.epochs, " --best-of 1 --out ", out,
          ranks > 1 ? absl::StrCat(" --world-size ", ranks, " --spawn") : "");
      std::printf("running %d rank(s): %s\n", ranks, command.c_str());
      std::fflush(stdout);
      run.load_before = LoadAverage();
      const auto start = std::chrono::steady_clock::now();
      RETURN_IF_ERROR(Shell(command, log));
      run.wall_seconds = std::chrono::duration<double>(
                             std::chrono::steady_clock::now() - start)
                             .count();
      run.load_after = LoadAverage();
      ASSIGN_OR_RETURN(const std::string text,
                       ReadFileToString(out + "/history.json"));
      for (const auto& e : nlohmann::json::parse(text)) {
        run.epoch_seconds.push_back(e["seconds"].get<double>());
        run.windows = e["windows"].get<int64_t>();
      }
      run.median = Median(run.epoch_seconds);
      std::printf("  median epoch %.1f s (%s)\n", run.median,
                  absl::StrJoin(run.epoch_seconds, ", ",
                                [](std::string* o, double v) {
                                  absl::StrAppendFormat(o, "%.1f", v);
                                })
                      .c_str());
      runs.push_back(run);
    }
  }

  // Speed-up of each rank count's median against 1 rank's (same repetition
  // when there is one).
  std::vector<double> one_rank;
  for (const Run& r : runs)
    if (r.ranks == 1) one_rank.push_back(r.median);
  const double base = Median(one_rank);

  char date[32];
  const std::time_t now = std::time(nullptr);
  std::strftime(date, sizeof(date), "%Y-%m-%d %H:%M", std::localtime(&now));
  std::string md = absl::StrCat(
      "# Data-parallel training: 1 vs N ranks (`dcm-bench distributed`)\n\n",
      "Measured ", date, " on this machine (",
      std::thread::hardware_concurrency(), " cores), row `", options.row,
      "` at its paper config, ", workload, ", batch 32, 1 LibTorch thread per "
      "rank, ",
      options.epochs,
      " epochs per run; `dcm-train train [--world-size N --spawn]` (c10d Gloo "
      "over 127.0.0.1). Epoch time includes the map gathering and the "
      "validation. Load average = /proc/loadavg before / after the run (other "
      "processes share the machine: read the speed-ups with it).\n\n",
      "| ranks | run | median epoch s | epochs (s) | windows/s | speed-up | "
      "load before / after |\n|---|---|---|---|---|---|---|\n");
  nlohmann::json j = {{"row", options.row},
                      {"workload", workload},
                      {"epochs", options.epochs},
                      {"cores", std::thread::hardware_concurrency()},
                      {"date", date},
                      {"runs", nlohmann::json::array()}};
  for (const Run& r : runs) {
    const std::string epochs = absl::StrJoin(
        r.epoch_seconds, ", ",
        [](std::string* o, double v) { absl::StrAppendFormat(o, "%.1f", v); });
    absl::StrAppendFormat(&md, "| %d | %d | %.1f | %s | %.0f | %.2fx | %.1f / %.1f |\n",
                          r.ranks, r.repetition + 1, r.median, epochs,
                          r.median > 0 ? r.windows / r.median : 0,
                          r.median > 0 ? base / r.median : 0, r.load_before,
                          r.load_after);
    j["runs"].push_back({{"ranks", r.ranks},
                         {"repetition", r.repetition},
                         {"epoch_seconds", r.epoch_seconds},
                         {"median_epoch_seconds", r.median},
                         {"windows_per_epoch", r.windows},
                         {"speedup", r.median > 0 ? base / r.median : 0},
                         {"load_before", r.load_before},
                         {"load_after", r.load_after},
                         {"wall_seconds", r.wall_seconds}});
  }
  std::printf("\n%s", md.c_str());
  RETURN_IF_ERROR(WriteFileAtomically(options.out_path, md));
  std::string json_path = options.out_path;
  if (json_path.size() > 3 && json_path.substr(json_path.size() - 3) == ".md")
    json_path.resize(json_path.size() - 3);
  RETURN_IF_ERROR(WriteFileAtomically(json_path + ".json", j.dump(2) + "\n"));
  std::filesystem::remove_all(options.work_dir);
  return absl::OkStatus();
}

}  // namespace dcm::bench
