#include "trainer/summary.h"

#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_format.h"
#include "common/file.h"
#include "common/status.h"

namespace dcm::trainer {

double InsideImageFraction(const SceneData& scene) {
  int64_t inside = 0;
  for (const Track& t : scene.tracks) {
    for (const auto& [frame, p] : t.pixel) {
      if (p.x >= 0 && p.y >= 0 && p.x < scene.image_width &&
          p.y < scene.image_height)
        ++inside;
    }
  }
  const int64_t all = scene.NumAnnotations();
  return all > 0 ? static_cast<double>(inside) / static_cast<double>(all) : 0.0;
}

absl::StatusOr<double> OnMaskFraction(const SceneData& scene,
                                      const std::string& mask_path, int value) {
  ASSIGN_OR_RETURN(const cv::Mat mask,
                   ReadImage(mask_path, cv::IMREAD_GRAYSCALE));
  int64_t on = 0;
  for (const Track& t : scene.tracks) {
    for (const auto& [frame, p] : t.pixel) {
      const double col = std::floor(p.x), row = std::floor(p.y);
      if (col >= 0 && row >= 0 && col < mask.cols && row < mask.rows &&
          mask.at<uint8_t>(static_cast<int>(row), static_cast<int>(col)) ==
              value) {
        ++on;
      }
    }
  }
  const int64_t all = scene.NumAnnotations();
  return all > 0 ? static_cast<double>(on) / static_cast<double>(all) : 0.0;
}

SceneSummary Summarize(const SceneData& scene,
                       const WindowOptions& window_options,
                       const SplitOptions& split_options) {
  SceneSummary s;
  s.name = scene.spec.name;
  s.pedestrians = static_cast<int64_t>(scene.tracks.size());
  s.annotated_frames = static_cast<int64_t>(scene.frames.size());
  s.annotations = scene.NumAnnotations();
  for (size_t i = 1; i < scene.frames.size(); ++i) {
    if (scene.frames[i] - scene.frames[i - 1] != scene.spec.frame_step)
      ++s.frame_gaps;
  }
  s.inside_image = InsideImageFraction(scene);
  std::vector<Window> windows = MakeWindows(scene, window_options);
  s.windows = static_cast<int64_t>(windows.size());
  s.samples = CountSamples(windows);
  const SplitWindows split =
      SplitByTime(scene, std::move(windows), split_options, window_options);
  for (int i = 0; i < kNumSplits; ++i) {
    s.split_windows[i] = static_cast<int64_t>(split.windows[i].size());
    s.split_samples[i] = CountSamples(split.windows[i]);
  }
  s.crossing_windows = split.crossing;
  s.split_agents = CountSplitAgents(split);
  return s;
}

std::string FormatSummaryTable(const std::vector<SceneSummary>& summaries) {
  std::string out =
      absl::StrFormat("%-10s %6s %7s %5s %8s %8s %18s %18s %8s %7s %18s %17s\n",
                      "scene", "peds", "frames", "gaps", "windows", "samples",
                      "train/val/test win", "train/val/test smp", "crossing",
                      "inside", "train/val/test ped", "val/test in train");
  for (const SceneSummary& s : summaries) {
    out += absl::StrFormat(
        "%-10s %6d %7d %5d %8d %8d %18s %18s %8d %6.1f%% %18s %17s\n", s.name,
        s.pedestrians, s.annotated_frames, s.frame_gaps, s.windows, s.samples,
        absl::StrFormat("%d/%d/%d", s.split_windows[0], s.split_windows[1],
                        s.split_windows[2]),
        absl::StrFormat("%d/%d/%d", s.split_samples[0], s.split_samples[1],
                        s.split_samples[2]),
        s.crossing_windows, 100.0 * s.inside_image,
        absl::StrFormat("%d/%d/%d", s.split_agents.agents[0],
                        s.split_agents.agents[1], s.split_agents.agents[2]),
        absl::StrFormat("%d/%d", s.split_agents.val_in_train,
                        s.split_agents.test_in_train));
  }
  return out;
}

absl::Status PrintSummary(const std::string& table, const nlohmann::json& json,
                          const std::string& json_path) {
  const std::string text = json.dump(2) + "\n";
  if (json_path == "-") {
    std::fputs(text.c_str(), stdout);
    return absl::OkStatus();
  }
  std::fputs(table.c_str(), stdout);
  if (!json_path.empty()) RETURN_IF_ERROR(WriteFileAtomically(json_path, text));
  return absl::OkStatus();
}

nlohmann::json SummaryToJson(const std::vector<SceneSummary>& summaries) {
  nlohmann::json scenes = nlohmann::json::array();
  for (const SceneSummary& s : summaries) {
    nlohmann::json j;
    j["name"] = s.name;
    j["pedestrians"] = s.pedestrians;
    j["annotated_frames"] = s.annotated_frames;
    j["annotations"] = s.annotations;
    j["frame_gaps"] = s.frame_gaps;
    j["windows"] = s.windows;
    j["samples"] = s.samples;
    for (int i = 0; i < kNumSplits; ++i) {
      const char* name = SplitName(static_cast<Split>(i));
      j["split_windows"][name] = s.split_windows[i];
      j["split_samples"][name] = s.split_samples[i];
    }
    j["crossing_windows"] = s.crossing_windows;
    for (int i = 0; i < kNumSplits; ++i) {
      j["split_pedestrians"][SplitName(static_cast<Split>(i))] =
          s.split_agents.agents[i];
    }
    j["val_pedestrians_in_train"] = s.split_agents.val_in_train;
    j["test_pedestrians_in_train"] = s.split_agents.test_in_train;
    j["inside_image_fraction"] = s.inside_image;
    scenes.push_back(j);
  }
  return {{"scenes", scenes}};
}

}  // namespace dcm::trainer
