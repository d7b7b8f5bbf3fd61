#include "trainer/dataset.h"

#include <algorithm>
#include <cmath>
#include <map>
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
  ASSIGN_OR_RETURN(const cv::Mat image, ReadImage(path, cv::IMREAD_UNCHANGED));
  return image.size();
}

// Returns a scene with `spec`, its homography and its reference image's
// size, and no annotations yet.
absl::StatusOr<SceneData> LoadGeometry(const SceneSpec& spec,
                                       const std::string& data_root) {
  SceneData scene;
  scene.spec = spec;
  ASSIGN_OR_RETURN(scene.homography,
                   LoadHomography(spec.homography, data_root));
  ASSIGN_OR_RETURN(const cv::Size size,
                   ImageSize(Resolve(data_root, spec.reference_image)));
  scene.image_width = size.width;
  scene.image_height = size.height;
  return scene;
}

// An annotation file's records, in metres or (vsp) in pixels.
struct Annotations {
  std::vector<Record> records;
  bool in_pixels = false;
};

absl::StatusOr<Annotations> ReadAnnotations(const SceneSpec& spec,
                                            const std::string& path) {
  Annotations a;
  switch (spec.format) {
    case AnnotationFormat::kEwap: {
      ASSIGN_OR_RETURN(a.records, ReadEwapObsmat(path));
      break;
    }
    case AnnotationFormat::kSgan: {
      ASSIGN_OR_RETURN(a.records, ReadSganText(path));
      break;
    }
    case AnnotationFormat::kVsp: {
      ASSIGN_OR_RETURN(const VspFile vsp, ReadVsp(path));
      a.records = SampleVsp(vsp, spec.frame_step, spec.vsp_origin[0],
                            spec.vsp_origin[1]);
      a.in_pixels = true;
      break;
    }
  }
  if (a.records.empty())
    return absl::InvalidArgumentError(absl::StrCat(path, ": no annotations"));
  return a;
}

// Tracks being collected, by agent id, and the annotated frames.
struct AgentTracks {
  std::map<int64_t, Track> by_agent;
  std::set<int64_t> frames;
};

// Adds `a`'s records, with frame and agent ids shifted, in pixels and metres.
absl::Status AddRecords(const Annotations& a, const std::string& path,
                        const Homography& homography, int64_t frame_shift,
                        int64_t agent_shift, AgentTracks* tracks) {
  // Frames need not share one phase of the step grid (ETH's annotation
  // restarts at another phase after a pause); windows require exact step
  // spacing, so a pause simply separates runs.
  for (const Record& r : a.records) {
    const int64_t agent = r.agent + agent_shift;
    const int64_t frame = r.frame + frame_shift;
    Track& track = tracks->by_agent[agent];
    track.agent = agent;
    const Point2 pixel =
        a.in_pixels ? r.position : homography.WorldToPixel(r.position);
    const Point2 world =
        a.in_pixels ? homography.PixelToWorld(r.position) : r.position;
    if (!IsFinite(pixel) || !IsFinite(world)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": agent ", r.agent, " frame ", r.frame,
                       " maps to a non-finite point"));
    }
    track.pixel[frame] = pixel;
    track.world[frame] = world;
    tracks->frames.insert(frame);
  }
  return absl::OkStatus();
}

void Finish(AgentTracks tracks, SceneData* scene) {
  scene->frames.assign(tracks.frames.begin(), tracks.frames.end());
  scene->tracks.reserve(tracks.by_agent.size());
  for (auto& [id, track] : tracks.by_agent)
    scene->tracks.push_back(std::move(track));
}

}  // namespace

absl::StatusOr<cv::Mat> ReadImage(const std::string& path, int flags) {
  cv::Mat image;
  try {
    image = cv::imread(path, flags);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot decode image: ", e.what()));
  }
  if (image.empty())
    return absl::NotFoundError(absl::StrCat(path, ": cannot read image"));
  return image;
}

int64_t SceneData::NumAnnotations() const {
  int64_t n = 0;
  for (const Track& t : tracks) n += static_cast<int64_t>(t.pixel.size());
  return n;
}

absl::StatusOr<SceneData> LoadScene(const SceneSpec& spec,
                                    const std::string& data_root) {
  ASSIGN_OR_RETURN(SceneData scene, LoadGeometry(spec, data_root));
  const std::string annotations = Resolve(data_root, spec.annotations);
  ASSIGN_OR_RETURN(const Annotations a, ReadAnnotations(spec, annotations));
  AgentTracks tracks;
  RETURN_IF_ERROR(AddRecords(a, annotations, scene.homography, 0, 0, &tracks));
  Finish(std::move(tracks), &scene);
  return scene;
}

absl::StatusOr<SceneData> LoadSceneFiles(const SceneSpec& spec,
                                         const std::vector<SceneFile>& files,
                                         const std::string& data_root,
                                         const SceneFilesOptions& options) {
  if (files.empty())
    return absl::InvalidArgumentError(
        absl::StrCat("scene '", spec.name, "': no annotation files"));
  ASSIGN_OR_RETURN(SceneData scene, LoadGeometry(spec, data_root));
  AgentTracks tracks;
  int64_t max_agent = 0;
  for (const SceneFile& file : files) {
    ASSIGN_OR_RETURN(Annotations a, ReadAnnotations(spec, file.path));
    if (options.round_decimals >= 0) {
      const double scale = std::pow(10.0, options.round_decimals);
      for (Record& r : a.records) {
        r.position = {std::nearbyint(r.position.x * scale) / scale,
                      std::nearbyint(r.position.y * scale) / scale};
      }
    }
    int64_t first = a.records.front().frame, last = first, top = 0;
    for (const Record& r : a.records) {
      first = std::min(first, r.frame);
      last = std::max(last, r.frame);
      top = std::max(top, r.agent);
    }
    SceneSegment segment;
    segment.file = file.path;
    segment.split = file.split;
    segment.rows = static_cast<int64_t>(a.records.size());
    if (!scene.segments.empty() && first <= scene.segments.back().last_frame) {
      // Another recording: past the previous file in time and in ids.
      segment.frame_shift = scene.segments.back().last_frame +
                            100 * static_cast<int64_t>(spec.frame_step) - first;
      segment.agent_shift = max_agent;
    }
    segment.first_frame = first + segment.frame_shift;
    segment.last_frame = last + segment.frame_shift;
    max_agent = std::max(max_agent, top + segment.agent_shift);
    RETURN_IF_ERROR(AddRecords(a, file.path, scene.homography,
                               segment.frame_shift, segment.agent_shift,
                               &tracks));
    scene.segments.push_back(std::move(segment));
  }
  Finish(std::move(tracks), &scene);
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
