// The ETH/UCY leave-one-scene-out protocol (Social GAN's splits, the field's
// standard benchmark): for test scene S, train on S/train/*, select on
// S/val/*, test on S/test/*, observing 8 and predicting 12 positions, errors
// in metres. The data is the layout of ../shared/data/ethucy_loo (README
// there): <data_root>/<scene>/{train,val,test}/<recording>[_train|_val].txt,
// read with Social GAN's sequence rule. Pixels (for the maps) come from each
// recording's camera, described in trainer/scenes/ethucy_loo.json relative to
// an image root (the paper protocol's data, ../shared/data/ethucy).
//
// The protocol shares the paper protocol's code: a recording is a SceneData
// read from several files (LoadSceneFiles), each file wholly one split
// (SceneData::segments), so MakeWindows, SplitByTime, the training data and
// Evaluate work on it unchanged. docs/data.md, "Leave-one-scene-out protocol".
#ifndef DCM_TRAINER_LOO_H_
#define DCM_TRAINER_LOO_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "trainer/dataset.h"
#include "trainer/evaluate.h"
#include "trainer/scene_spec.h"
#include "trainer/windows.h"

namespace dcm::trainer {

// One recording of the layout: its scene description (the paper protocol's
// schema; `annotations` is the recording's file stem, every other path is
// relative to the image root) and the camera that filmed it.
struct LooRecording {
  SceneSpec spec;
  // Recordings of one camera share their pixels ("eth", "hotel", "zara",
  // "students").
  std::string camera;
  // The walkable mask its ground-truth points are checked on (1 = walkable),
  // relative to the image root.
  std::string walkable_mask;
};

// Parses a leave-one-scene-out description ({"scenes": [...]} with the
// fields of a scene description plus "camera" and "walkable_mask"). `source`
// names it in errors.
absl::StatusOr<std::vector<LooRecording>> ParseLooDescription(
    const std::string& text, const std::string& source);

// The built-in description, trainer/scenes/ethucy_loo.json.
const std::string& BuiltinEthUcyLooScenes();

// Where the protocol's files are.
struct LooSource {
  // The layout's root (../shared/data/ethucy_loo).
  std::string data_root;
  // Root of the cameras' homographies, reference images and masks
  // (../shared/data/ethucy).
  std::string image_root;
  // Description file; empty = the built-in one.
  std::string description_file;
  // Test scenes to load (folders of data_root); empty = every folder.
  std::vector<std::string> only;
};

// One test scene of the protocol, loaded.
//
// Every SceneData here has its spec's paths made absolute (annotations under
// the data root, the rest under the image root), so Resolve(any_root, path)
// finds them, and its pixels are its camera's.
struct LooScene {
  // The scene folder: eth, hotel, univ, zara1 or zara2.
  std::string name;
  // One SceneData per training recording (named by it, e.g. "biwi_hotel"),
  // in file-name order: the windows of X_train.txt are its train split and
  // those of X_val.txt its val split.
  std::vector<SceneData> training;
  std::vector<LooRecording> training_recordings;
  // The test files (all one camera; univ: students001 then students003) as
  // one SceneData named `name`, every window in the test split. Its map is
  // MapEncoder_R(test.spec.reference_image); its pixels are that image's.
  SceneData test;
  std::vector<LooRecording> test_recordings;

  // Training recordings filmed by the test scene's camera (univ:
  // uni_examples; zara1: crowds_zara02, crowds_zara03; zara2: crowds_zara01,
  // crowds_zara03; none for eth and hotel).
  std::vector<std::string> TrainingRecordingsOfTestCamera() const;
};

// The test scene folders under `source.data_root` (or `source.only`), in
// name order. INVALID_ARGUMENT names an unknown scene in `only`.
absl::StatusOr<std::vector<std::string>> LooSceneNames(const LooSource& source);

// Loads test scene `name`: every file of its train/, val/ and test/ folders,
// rounded to 4 decimals as Social GAN's loader does. Errors name the file (a
// file of an undescribed recording, a test scene mixing cameras, a
// malformed row with its line).
absl::StatusOr<LooScene> LoadLooScene(const LooSource& source,
                                      const std::string& name);

// Loads what `dcm-train eval --protocol loo --split S` evaluates: for the
// test split the test SceneData of every selected scene (named by the
// scene); for train or val every training recording of every selected
// scene, named "<scene>/<recording>". Logs one line per scene.
absl::StatusOr<std::vector<SceneData>> LoadLooEvalScenes(
    const LooSource& source, Split split);

// Formats results as one row per scene and an Average row, one column per
// model, "ADE / FDE" in metres to 3 decimals (the data README's precision),
// with the samples evaluated.
std::string FormatLooTable(const std::vector<EvaluationResult>& results);

// Social GAN's sequences: 8 observed + 12 predicted frames, at least 2
// pedestrians present at all 20.
WindowOptions LooWindowOptions();

// Wraps a predictor of positions so that it predicts in world metres: the
// observed pixels are mapped to metres through the scene's homography, the
// inner predictor's output back to pixels. Constant velocity and Linear of
// the protocol run this way (the README's constant velocity is in metres; in
// ETH's and HOTEL's pixels it is not the same prediction). The inner
// predictor must not depend on pixel positions (no maps).
std::unique_ptr<WindowPredictor> PredictInMetres(
    std::unique_ptr<WindowPredictor> inner);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_LOO_H_
