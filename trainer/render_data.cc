#include "trainer/render_data.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "common/file.h"
#include "common/status.h"
#include "maps/render.h"

namespace dcm::trainer {
namespace {

// A bright colour per agent id (golden-ratio hue steps).
cv::Scalar AgentColour(int64_t agent) {
  const double hue =
      std::fmod(static_cast<double>(agent) * 0.61803398875, 1.0) * 180.0;
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue, 220, 255)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
  return cv::Scalar(c[0], c[1], c[2]);
}

absl::StatusOr<cv::Mat> ReadReference(const SceneData& scene,
                                      const std::string& data_root) {
  const std::string path = Resolve(data_root, scene.spec.reference_image);
  cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  if (image.empty())
    return absl::NotFoundError(absl::StrCat(path, ": cannot read image"));
  return image;
}

// Splits a track into runs of consecutive annotated frames.
std::vector<std::vector<Point2>> Runs(const Track& track, int frame_step) {
  std::vector<std::vector<Point2>> runs;
  int64_t previous = 0;
  for (const auto& [frame, p] : track.pixel) {
    if (runs.empty() || frame - previous != frame_step) runs.emplace_back();
    runs.back().push_back(p);
    previous = frame;
  }
  return runs;
}

}  // namespace

absl::StatusOr<maps::LabelLayers> BuildSceneLabels(
    const SceneData& scene, const std::string& data_root,
    const maps::LabelOptions& options) {
  ASSIGN_OR_RETURN(const maps::LabelSpec spec,
                   maps::ParseLabelSpec(scene.spec.labels));
  auto layers = maps::BuildLabels(
      spec, data_root, cv::Size(scene.image_width, scene.image_height),
      options);
  if (!layers.ok()) {
    return absl::Status(layers.status().code(),
                        absl::StrCat("scene '", scene.spec.name,
                                     "' labels: ", layers.status().message()));
  }
  return layers;
}

absl::StatusOr<RenderedScene> RenderScene(
    const SceneData& scene, const std::string& data_root,
    const maps::LabelOptions& label_options, const std::string& out_dir) {
  RETURN_IF_ERROR(MakeDirectories(out_dir));
  ASSIGN_OR_RETURN(const cv::Mat reference, ReadReference(scene, data_root));
  RenderedScene rendered;

  cv::Mat tracks = reference * 0.6;
  for (const Track& t : scene.tracks) {
    RETURN_IF_ERROR(maps::DrawTracks(&tracks, Runs(t, scene.spec.frame_step),
                                     AgentColour(t.agent)));
  }
  rendered.tracks_png =
      absl::StrCat(out_dir, "/", scene.spec.name, "_tracks.png");
  RETURN_IF_ERROR(maps::WritePng(rendered.tracks_png, tracks));

  ASSIGN_OR_RETURN(const maps::LabelLayers layers,
                   BuildSceneLabels(scene, data_root, label_options));
  for (maps::LabelType type :
       {maps::LabelType::kWalkable, maps::LabelType::kObstacle}) {
    ASSIGN_OR_RETURN(const cv::Mat picture,
                     maps::RenderLabelLayer(reference, layers.layer(type)));
    const std::string path = absl::StrCat(out_dir, "/", scene.spec.name, "_",
                                          maps::LabelTypeName(type), ".png");
    RETURN_IF_ERROR(maps::WritePng(path, picture));
    rendered.label_pngs.push_back(path);
    rendered.label_stats.push_back(absl::StrCat(
        maps::LabelTypeName(type), ": ",
        maps::FormatLayerStats(maps::ComputeLayerStats(layers.layer(type)))));
  }
  return rendered;
}

absl::Status RenderExamplePredictions(WindowPredictor& model,
                                      const SceneData& scene,
                                      const std::string& data_root,
                                      const std::vector<Window>& windows,
                                      const WindowOptions& window_options,
                                      int num_windows,
                                      const std::string& out_path,
                                      int num_samples) {
  if (windows.empty())
    return absl::FailedPreconditionError("no windows to draw");
  constexpr double kScale = 2.0;
  ASSIGN_OR_RETURN(const cv::Mat reference, ReadReference(scene, data_root));
  cv::Mat canvas;
  cv::resize(reference * 0.7, canvas, cv::Size(), kScale, kScale,
             cv::INTER_LINEAR);
  const auto scaled = [&](std::vector<Point2> points) {
    for (Point2& p : points) p = kScale * p;
    return points;
  };
  const int n = std::min<int>(num_windows, static_cast<int>(windows.size()));
  const int obs = window_options.obs_len;
  size_t drawn = 1;  // samples per agent the model returned
  for (int k = 0; k < n; ++k) {
    const Window& w = windows[static_cast<size_t>(k) * windows.size() / n];
    std::vector<std::vector<Point2>> observed;
    for (const AgentWindow& a : w.agents)
      observed.emplace_back(a.pixel.begin(), a.pixel.begin() + obs);
    ASSIGN_OR_RETURN(
        const auto samples,
        model.Predict(scene, observed, window_options.pred_len,
                      std::max(1, num_samples)));
    const bool many = samples.size() > 1;
    drawn = samples.size();
    for (size_t i = 0; i < w.agents.size(); ++i) {
      const AgentWindow& a = w.agents[i];
      // Futures start at the last observed point so the lines join.
      std::vector<Point2> truth(a.pixel.begin() + obs - 1, a.pixel.end());
      const maps::TrackStyle style{.thickness = 2, .point_radius = 2};
      const maps::TrackStyle thin{.thickness = 1, .point_radius = 0};
      for (const auto& sample : samples) {
        std::vector<Point2> predicted = {a.pixel[obs - 1]};
        predicted.insert(predicted.end(), sample[i].begin(), sample[i].end());
        const std::vector<Point2> line = scaled(predicted);
        RETURN_IF_ERROR(maps::DrawTracks(&canvas, {line}, {0, 220, 0},
                                         many ? thin : style));
        if (many) {
          cv::circle(canvas,
                     cv::Point(static_cast<int>(std::lround(line.back().x)),
                               static_cast<int>(std::lround(line.back().y))),
                     2, {0, 220, 0}, cv::FILLED, cv::LINE_AA);
        }
      }
      RETURN_IF_ERROR(maps::DrawTracks(&canvas, {scaled(observed[i])},
                                       {255, 80, 0}, style));
      RETURN_IF_ERROR(
          maps::DrawTracks(&canvas, {scaled(truth)}, {0, 0, 255}, style));
    }
  }
  const std::string what =
      drawn > 1 ? absl::StrCat(drawn, " samples") : "predicted";
  cv::putText(canvas,
              scene.spec.name + ": " + model.name() +
                  "  (blue observed, red truth, green " + what + ")",
              {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1,
              cv::LINE_AA);
  return maps::WritePng(out_path, canvas);
}

}  // namespace dcm::trainer
