#include "trainer/dataset.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "absl/strings/str_cat.h"
#include "common/status.h"
#include "trainer/readers.h"

namespace dcm::trainer {
namespace {

absl::StatusOr<Homography> LoadHomography(const HomographySpec& spec,
                                          const std::string& data_root) {
  if (spec.matrix.has_value())
    return Homography::FromWorldFromPixel(*spec.matrix, spec.pixel_order);
  return Homography::ReadFile(Resolve(data_root, spec.file), spec.pixel_order);
}

// Returns the image size without keeping the pixels.
absl::StatusOr<cv::Size> ImageSize(const std::string& path) {
  cv::Mat image;
  try {
    image = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot decode image: ", e.what()));
  }
  if (image.empty())
    return absl::NotFoundError(absl::StrCat(path, ": cannot read image"));
  return image.size();
}

}  // namespace

int64_t SceneData::NumAnnotations() const {
  int64_t n = 0;
  for (const Track& t : tracks) n += static_cast<int64_t>(t.pixel.size());
  return n;
}

absl::StatusOr<SceneData> LoadScene(const SceneSpec& spec,
                                    const std::string& data_root) {
  SceneData scene;
  scene.spec = spec;
  ASSIGN_OR_RETURN(scene.homography,
                   LoadHomography(spec.homography, data_root));
  ASSIGN_OR_RETURN(const cv::Size size,
                   ImageSize(Resolve(data_root, spec.reference_image)));
  scene.image_width = size.width;
  scene.image_height = size.height;

  const std::string annotations = Resolve(data_root, spec.annotations);
  std::vector<Record> records;
  bool records_in_pixels = false;
  switch (spec.format) {
    case AnnotationFormat::kEwap: {
      ASSIGN_OR_RETURN(records, ReadEwapObsmat(annotations));
      break;
    }
    case AnnotationFormat::kSgan: {
      ASSIGN_OR_RETURN(records, ReadSganText(annotations));
      break;
    }
    case AnnotationFormat::kVsp: {
      ASSIGN_OR_RETURN(const VspFile vsp, ReadVsp(annotations));
      records = SampleVsp(vsp, spec.frame_step, spec.vsp_origin[0],
                          spec.vsp_origin[1]);
      records_in_pixels = true;
      break;
    }
  }

  if (records.empty())
    return absl::InvalidArgumentError(
        absl::StrCat(annotations, ": no annotations"));
  // Frames need not share one phase of the step grid (ETH's annotation
  // restarts at another phase after a pause); windows require exact step
  // spacing, so a pause simply separates runs.
  std::map<int64_t, Track> by_agent;
  std::set<int64_t> frames;
  for (const Record& r : records) {
    Track& track = by_agent[r.agent];
    track.agent = r.agent;
    const Point2 pixel = records_in_pixels
                             ? r.position
                             : scene.homography.WorldToPixel(r.position);
    const Point2 world = records_in_pixels
                             ? scene.homography.PixelToWorld(r.position)
                             : r.position;
    if (!IsFinite(pixel) || !IsFinite(world)) {
      return absl::InvalidArgumentError(
          absl::StrCat(annotations, ": agent ", r.agent, " frame ", r.frame,
                       " maps to a non-finite point"));
    }
    track.pixel[r.frame] = pixel;
    track.world[r.frame] = world;
    frames.insert(r.frame);
  }
  scene.frames.assign(frames.begin(), frames.end());
  scene.tracks.reserve(by_agent.size());
  for (auto& [id, track] : by_agent) scene.tracks.push_back(std::move(track));
  return scene;
}

absl::StatusOr<std::vector<SceneData>> LoadScenes(
    const std::vector<SceneSpec>& specs, const std::string& data_root) {
  std::vector<SceneData> scenes;
  for (const SceneSpec& spec : specs) {
    ASSIGN_OR_RETURN(SceneData scene, LoadScene(spec, data_root));
    scenes.push_back(std::move(scene));
  }
  return scenes;
}

}  // namespace dcm::trainer
