#include "trainer/training_data.h"

#include <cmath>
#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_cat.h"
#include "common/status.h"
#include "trainer/render_data.h"

namespace dcm::trainer {

double RmsStepLength(const std::vector<Window>& windows) {
  double sum = 0;
  int64_t n = 0;
  for (const Window& w : windows) {
    for (const AgentWindow& a : w.agents) {
      for (size_t t = 1; t < a.pixel.size(); ++t) {
        const Point2 d = a.pixel[t] - a.pixel[t - 1];
        sum += d.x * d.x + d.y * d.y;
        ++n;
      }
    }
  }
  return n > 0 && sum > 0 ? std::sqrt(sum / static_cast<double>(n)) : 1.0;
}

std::optional<std::array<double, 9>> WorldFromPixelOf(const SceneData& scene) {
  if (scene.spec.homography.file.empty() &&
      !scene.spec.homography.matrix.has_value()) {
    return std::nullopt;
  }
  const Eigen::Matrix3d& h = scene.homography.world_from_pixel();
  std::array<double, 9> m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m[3 * r + c] = h(r, c);
  return m;
}

absl::StatusOr<SceneTrainingData> PrepareScene(const SceneData& scene,
                                               const std::string& data_root,
                                               const PrepareOptions& options) {
  SceneTrainingData data;
  data.name = scene.spec.name;
  data.width = scene.image_width;
  data.height = scene.image_height;
  SplitWindows split = SplitByTime(scene, MakeWindows(scene, options.windows),
                                   options.splits, options.windows);
  data.windows = std::move(split.windows);
  data.shared_removed = split.shared_removed;
  if (data.windows[static_cast<int>(Split::kTrain)].empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("scene '", data.name, "' has no training windows"));
  }
  data.scale = RmsStepLength(data.windows[static_cast<int>(Split::kTrain)]);
  data.world_from_pixel = WorldFromPixelOf(scene);

  const std::string image_path = Resolve(data_root, scene.spec.reference_image);
  const cv::Mat bgr = cv::imread(image_path, cv::IMREAD_COLOR);
  if (bgr.empty())
    return absl::NotFoundError(absl::StrCat(image_path, ": cannot read image"));
  const size_t plane = static_cast<size_t>(data.width) * data.height;
  data.image.resize(3 * plane);
  for (int r = 0; r < data.height; ++r) {
    for (int c = 0; c < data.width; ++c) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(r, c);
      const size_t i = static_cast<size_t>(r) * data.width + c;
      data.image[i] = p[2] / 255.0f;  // R
      data.image[plane + i] = p[1] / 255.0f;
      data.image[2 * plane + i] = p[0] / 255.0f;
    }
  }

  ASSIGN_OR_RETURN(const maps::LabelLayers layers,
                   BuildSceneLabels(scene, data_root, options.labels));
  data.labels.resize(2 * plane);
  int type_index = 0;
  for (maps::LabelType type :
       {maps::LabelType::kWalkable, maps::LabelType::kObstacle}) {
    const cv::Mat& layer = layers.layer(type);
    int64_t labelled = 0;
    for (int r = 0; r < data.height; ++r) {
      for (int c = 0; c < data.width; ++c) {
        const int8_t v = layer.at<int8_t>(r, c);
        data.labels[type_index * plane + static_cast<size_t>(r) * data.width +
                    c] = v;
        labelled += v != 0;
      }
    }
    data.labelled_fraction[type_index] = static_cast<double>(labelled) / plane;
    ++type_index;
  }
  return data;
}

}  // namespace dcm::trainer
