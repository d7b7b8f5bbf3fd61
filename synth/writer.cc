#include "synth/writer.h"

#include <algorithm>
#include <cstdlib>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "nlohmann/json.hpp"

namespace dcm::synth {
namespace {

using Json = nlohmann::ordered_json;

Json SceneEntry(const Scene& scene) {
  const std::string& name = scene.options.name;
  const std::string walkable = name + "/walkable.png";
  Json walkable_positive = Json::object();
  walkable_positive["mask"] = walkable;
  walkable_positive["positive"] = Json::array({1});
  walkable_positive["negative"] = Json::array({0});
  Json map_obstacle = Json::object();
  map_obstacle["mask"] = name + "/map.png";
  map_obstacle["positive"] = "nonzero";
  Json walkable_free = Json::object();
  walkable_free["mask"] = walkable;
  walkable_free["negative"] = Json::array({1});

  Json entry = Json::object();
  entry["name"] = name;
  entry["format"] = "ewap";
  entry["annotations"] = name + "/obsmat.txt";
  entry["homography"] = Json::object();
  entry["homography"]["file"] = name + "/H.txt";
  entry["homography"]["pixel_order"] = "row_col";
  entry["reference_image"] = name + "/reference.png";
  entry["frame_step"] = scene.options.frame_step;
  entry["seconds_per_step"] = scene.options.seconds_per_step;
  entry["labels"] = Json::object();
  entry["labels"]["walkable"] = Json::array({walkable_positive});
  entry["labels"]["obstacle"] = Json::array({map_obstacle, walkable_free});
  return entry;
}

}  // namespace

double RoundAsPrinted(double v) {
  return std::strtod(absl::StrFormat("%.7e", v).c_str(), nullptr);
}

std::string FormatObsmat(const Scene& scene) {
  struct Row {
    int frame, id;
    Point2 pos, vel;
  };
  const double dt = scene.options.seconds_per_step;
  std::vector<Row> rows;
  for (const Track& t : scene.tracks) {
    const std::vector<Point2>& w = t.world;
    const size_t n = w.size();
    for (size_t i = 0; i < n; ++i) {
      Point2 vel{0, 0};
      if (n > 1) {
        const size_t lo = i == 0 ? 0 : i - 1;
        const size_t hi = i + 1 == n ? i : i + 1;
        vel = (1.0 / (dt * (hi - lo))) * (w[hi] - w[lo]);
      }
      rows.push_back(
          {(t.first_frame + static_cast<int>(i)) * scene.options.frame_step,
           t.id, w[i], vel});
    }
  }
  std::sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) {
    return std::tie(a.frame, a.id) < std::tie(b.frame, b.id);
  });
  std::string out;
  out.reserve(rows.size() * 129);
  for (const Row& r : rows) {
    absl::StrAppendFormat(
        &out, "%16.7e%16.7e%16.7e%16.7e%16.7e%16.7e%16.7e%16.7e\n",
        static_cast<double>(r.frame), static_cast<double>(r.id), r.pos.x, 0.0,
        r.pos.y, r.vel.x, 0.0, r.vel.y);
  }
  return out;
}

std::string FormatHomography(const Scene& scene) {
  std::string out;
  for (int r = 0; r < 3; ++r) {
    const auto& m = scene.world_from_row_col;
    absl::StrAppendFormat(&out, "%16.7e%16.7e%16.7e\n", m(r, 0), m(r, 1),
                          m(r, 2));
  }
  return out;
}

absl::StatusOr<std::string> MergeScenesJson(
    const std::optional<std::string>& existing, const Scene& scene) {
  Json doc = {{"scenes", Json::array()}};
  if (existing.has_value()) {
    doc = Json::parse(*existing, nullptr, /*allow_exceptions=*/false);
    if (!doc.is_object() || !doc.contains("scenes") ||
        !doc["scenes"].is_array()) {
      return absl::FailedPreconditionError(
          "existing scenes.json is not an object with a \"scenes\" array; not "
          "overwriting it");
    }
  }
  Json kept = Json::array();
  for (const Json& entry : doc["scenes"]) {
    if (!(entry.is_object() && entry.value("name", "") == scene.options.name))
      kept.push_back(entry);
  }
  kept.push_back(SceneEntry(scene));
  doc["scenes"] = std::move(kept);
  return doc.dump(2) + "\n";
}

}  // namespace dcm::synth
