// Scene descriptions: the JSON files (kept in the repository, e.g.
// trainer/scenes/ethucy.json) that say where a scene's annotations, homography,
// reference image and label sources are, relative to a data root given on the
// command line. A user adds a scene by adding a description; see
// docs/scenes.md for the schema.
#ifndef DCM_TRAINER_SCENE_SPEC_H_
#define DCM_TRAINER_SCENE_SPEC_H_

#include <Eigen/Core>
#include <array>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/homography.h"

namespace dcm::trainer {

// The annotation file formats the readers understand.
enum class AnnotationFormat {
  kEwap,  // ETH/HOTEL obsmat.txt: frame ped x z y vx vz vy, metres.
  kVsp,   // UCY .vsp splines, pixels with the origin at `vsp_origin`, y up.
  kSgan,  // Social GAN 4-column text: frame ped x y, metres.
};

// Returns "ewap", "vsp" or "sgan".
const char* AnnotationFormatName(AnnotationFormat format);

// Where the homography comes from: a file or an inline matrix, mapping
// homogeneous pixels in `pixel_order` to world metres.
struct HomographySpec {
  std::string file;  // Relative to the data root; or empty.
  std::optional<Eigen::Matrix3d> matrix;  // Inline world_from_pixel; or unset.
  PixelOrder pixel_order = PixelOrder::kColRow;
};

// One scene's description. Paths are as written in the file (relative to the
// data root); use Resolve() to get a path to open.
struct SceneSpec {
  std::string name;
  AnnotationFormat format = AnnotationFormat::kEwap;
  std::string annotations;
  HomographySpec homography;
  std::string reference_image;
  // Video frames between two annotated frames (6 for ETH, 10 elsewhere).
  int frame_step = 10;
  double seconds_per_step = 0.4;
  // For kVsp: the pixel (column, row) of the .vsp origin.
  std::array<double, 2> vsp_origin = {0.0, 0.0};
  // Label sources (the maps library's schema), passed through unparsed.
  nlohmann::json labels;
};

// Parses a scene description file's text. `source` names it in errors.
// Fails with INVALID_ARGUMENT naming the scene and field on a bad entry.
absl::StatusOr<std::vector<SceneSpec>> ParseSceneFile(
    const std::string& text, const std::string& source);

// Reads and parses the scene description file at `path`.
absl::StatusOr<std::vector<SceneSpec>> ReadSceneFile(const std::string& path);

// Returns `relative` joined to `data_root`.
std::string Resolve(const std::string& data_root, const std::string& relative);

// The description of the five real ETH/UCY scenes, built into the binary
// from trainer/scenes/ethucy.json.
const std::string& BuiltinEthUcyScenes();

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_SCENE_SPEC_H_
