#include "trainer/loo_summary.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/status.h"
#include "trainer/summary.h"

namespace dcm::trainer {
namespace {

std::string PixelTransform(const HomographySpec& h) {
  const char* order =
      h.pixel_order == PixelOrder::kRowCol ? "row first" : "column first";
  if (!h.file.empty()) return absl::StrCat("inverse of ", h.file, ", ", order);
  const Eigen::Matrix3d& m = *h.matrix;
  if (m(0, 1) == 0 && m(1, 0) == 0 && m(2, 0) == 0 && m(2, 1) == 0 &&
      m(2, 2) == 1 && h.pixel_order == PixelOrder::kColRow) {
    // The UCY scaling of the Social GAN files.
    auto axis = [](double offset, double scale, const char* pixel) {
      if (offset == 0) return absl::StrFormat("%.10g %s", scale, pixel);
      return absl::StrFormat("%.10g %c %.10g %s", offset, scale < 0 ? '-' : '+',
                             std::abs(scale), pixel);
    };
    return absl::StrCat("X = ", axis(m(0, 2), m(0, 0), "col"),
                        ", Y = ", axis(m(1, 2), m(1, 1), "row"));
  }
  std::vector<std::string> rows;
  for (int r = 0; r < 3; ++r) {
    rows.push_back(
        absl::StrFormat("[%.10g, %.10g, %.10g]", m(r, 0), m(r, 1), m(r, 2)));
  }
  return absl::StrCat("inverse of world_from_pixel [",
                      absl::StrJoin(rows, ", "), "], ", order);
}

}  // namespace

std::vector<LooSplitCounts> CountLooSplits(const LooScene& scene,
                                           const WindowOptions& windows) {
  std::vector<LooSplitCounts> rows(kNumSplits);
  for (int s = 0; s < kNumSplits; ++s) {
    rows[s].scene = scene.name;
    rows[s].split = static_cast<Split>(s);
  }
  auto add = [&](const SceneData& data) {
    for (const SceneSegment& seg : data.segments) {
      ++rows[static_cast<int>(seg.split)].files;
      rows[static_cast<int>(seg.split)].lines += seg.rows;
    }
    const SplitWindows split =
        SplitByTime(data, MakeWindows(data, windows), SplitOptions{}, windows);
    for (int s = 0; s < kNumSplits; ++s) {
      rows[s].sequences += static_cast<int64_t>(split.windows[s].size());
      rows[s].samples += CountSamples(split.windows[s]);
    }
  };
  for (const SceneData& data : scene.training) add(data);
  add(scene.test);
  return rows;
}

absl::StatusOr<LooRecordingCheck> CheckLooRecording(
    const SceneData& recording, const LooRecording& description,
    const std::string& image_root) {
  LooRecordingCheck c;
  c.recording = description.spec.name;
  c.camera = description.camera;
  c.reference_image = description.spec.reference_image;
  c.walkable_mask = description.walkable_mask;
  c.points = recording.NumAnnotations();
  c.inside_image = InsideImageFraction(recording);
  ASSIGN_OR_RETURN(
      c.on_walkable,
      OnMaskFraction(recording, Resolve(image_root, description.walkable_mask),
                     1));
  return c;
}

LooTestMap DescribeLooTestMap(const LooScene& scene) {
  const LooRecording& first = scene.test_recordings.front();
  LooTestMap m;
  m.scene = scene.name;
  m.camera = first.camera;
  m.reference_image = first.spec.reference_image;
  m.image_width = scene.test.image_width;
  m.image_height = scene.test.image_height;
  m.pixel_transform = PixelTransform(first.spec.homography);
  m.camera_in_training = scene.TrainingRecordingsOfTestCamera();
  return m;
}

std::string FormatLooSummary(const LooSummary& summary) {
  std::string out =
      absl::StrFormat("%-6s %-5s %5s %7s %9s %8s\n", "scene", "split", "files",
                      "lines", "sequences", "samples");
  for (const LooSplitCounts& r : summary.splits) {
    out += absl::StrFormat("%-6s %-5s %5d %7d %9d %8d\n", r.scene,
                           SplitName(r.split), r.files, r.lines, r.sequences,
                           r.samples);
  }
  out += absl::StrFormat("\n%-14s %-9s %-24s %-24s %7s %7s %8s\n", "recording",
                         "camera", "reference image", "walkable mask", "points",
                         "inside", "walkable");
  for (const LooRecordingCheck& r : summary.recordings) {
    out += absl::StrFormat("%-14s %-9s %-24s %-24s %7d %6.1f%% %7.1f%%\n",
                           r.recording, r.camera, r.reference_image,
                           r.walkable_mask, r.points, 100.0 * r.inside_image,
                           100.0 * r.on_walkable);
  }
  out += absl::StrFormat("\n%-6s %-9s %-24s %-8s %s; %s\n", "test", "camera",
                         "map = MapEncoder_R of", "size", "pixel transform",
                         "training recordings of the same camera");
  for (const LooTestMap& m : summary.maps) {
    out += absl::StrFormat(
        "%-6s %-9s %-24s %-8s %s; %s\n", m.scene, m.camera, m.reference_image,
        absl::StrFormat("%dx%d", m.image_width, m.image_height),
        m.pixel_transform,
        m.camera_in_training.empty()
            ? "none"
            : absl::StrJoin(m.camera_in_training, ", "));
  }
  return out;
}

nlohmann::json LooSummaryToJson(const LooSummary& summary) {
  nlohmann::json splits = nlohmann::json::array();
  for (const LooSplitCounts& r : summary.splits) {
    splits.push_back({{"scene", r.scene},
                      {"split", SplitName(r.split)},
                      {"files", r.files},
                      {"lines", r.lines},
                      {"sequences", r.sequences},
                      {"samples", r.samples}});
  }
  nlohmann::json recordings = nlohmann::json::array();
  for (const LooRecordingCheck& r : summary.recordings) {
    recordings.push_back({{"recording", r.recording},
                          {"camera", r.camera},
                          {"reference_image", r.reference_image},
                          {"walkable_mask", r.walkable_mask},
                          {"points", r.points},
                          {"inside_image_fraction", r.inside_image},
                          {"on_walkable_fraction", r.on_walkable}});
  }
  nlohmann::json maps = nlohmann::json::array();
  for (const LooTestMap& m : summary.maps) {
    maps.push_back({{"scene", m.scene},
                    {"camera", m.camera},
                    {"reference_image", m.reference_image},
                    {"image_size", {m.image_width, m.image_height}},
                    {"pixel_transform", m.pixel_transform},
                    {"camera_in_training", m.camera_in_training}});
  }
  return {{"protocol", "loo"},
          {"splits", splits},
          {"recordings", recordings},
          {"test_maps", maps}};
}

LooSource LooSourceOf(const SceneSelection& selection) {
  LooSource source;
  source.data_root = selection.data_root;
  source.image_root =
      selection.image_root.empty()
          ? (std::filesystem::path(selection.data_root) / ".." / "ethucy")
                .lexically_normal()
                .string()
          : selection.image_root;
  source.description_file = selection.scene_file;
  source.only = selection.only;
  return source;
}

absl::Status RunLooDataSummary(const DataSummaryOptions& options) {
  if (options.disjoint_splits) {
    return absl::InvalidArgumentError(
        "--disjoint-splits: the leave-one-scene-out splits are files (no "
        "window shares frames across them); not available with --protocol "
        "loo");
  }
  const LooSource source = LooSourceOf(options.scenes);
  ASSIGN_OR_RETURN(const std::vector<std::string> names, LooSceneNames(source));
  LooSummary summary;
  std::set<std::string> checked;
  // Test recordings that no selected scene trains on, checked as tested.
  std::vector<LooRecordingCheck> tested_only;
  for (const std::string& name : names) {
    spdlog::info("loading test scene {} ({}/{})", name, summary.maps.size() + 1,
                 names.size());
    ASSIGN_OR_RETURN(const LooScene scene, LoadLooScene(source, name));
    for (LooSplitCounts& r : CountLooSplits(scene, LooWindowOptions()))
      summary.splits.push_back(std::move(r));
    for (size_t i = 0; i < scene.training.size(); ++i) {
      const LooRecording& r = scene.training_recordings[i];
      if (!checked.insert(r.spec.name).second) continue;
      ASSIGN_OR_RETURN(
          LooRecordingCheck c,
          CheckLooRecording(scene.training[i], r, source.image_root));
      summary.recordings.push_back(std::move(c));
    }
    if (scene.test_recordings.size() == 1) {
      ASSIGN_OR_RETURN(LooRecordingCheck c,
                       CheckLooRecording(scene.test, scene.test_recordings[0],
                                         source.image_root));
      tested_only.push_back(std::move(c));
    }
    summary.maps.push_back(DescribeLooTestMap(scene));
  }
  for (LooRecordingCheck& c : tested_only) {
    if (checked.insert(c.recording).second)
      summary.recordings.push_back(std::move(c));
  }
  std::sort(summary.recordings.begin(), summary.recordings.end(),
            [](const LooRecordingCheck& a, const LooRecordingCheck& b) {
              return a.recording < b.recording;
            });
  return PrintSummary(FormatLooSummary(summary), LooSummaryToJson(summary),
                      options.json_path);
}

}  // namespace dcm::trainer
