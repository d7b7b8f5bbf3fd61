// The evaluation harness: predicts every agent of every window of a split and
// reports ADE / FDE in pixels (the paper's Table I units) and metres, per
// scene and as the unweighted average over scenes, and from the same samples
// the sample metrics of predictor/sample_metrics.h (docs/metrics.md).
#ifndef DCM_TRAINER_EVALUATE_H_
#define DCM_TRAINER_EVALUATE_H_

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "predictor/metrics.h"
#include "predictor/sample_metrics.h"
#include "trainer/dataset.h"
#include "trainer/windows.h"

namespace dcm::trainer {

// Predicts all agents of one window together (so a social model sees them
// all). Implementations must be safe to call from one thread at a time.
class WindowPredictor {
 public:
  virtual ~WindowPredictor() = default;

  // Short name used in tables ("linear", "cv", ...).
  virtual std::string name() const = 0;

  // Returns samples[k][i], the `pred_len` predicted pixel positions of agent
  // i in sample k, given observed[i] (its obs_len observed pixel positions,
  // oldest first) in `scene`. A deterministic predictor may return one sample
  // whatever `num_samples` is.
  virtual absl::StatusOr<std::vector<std::vector<predictor::Trajectory>>>
  Predict(const SceneData& scene,
          const std::vector<std::vector<Point2>>& observed, int pred_len,
          int num_samples) = 0;

  // Number of agents for which the predictor fell back to a simpler rule
  // (e.g. the Kalman fit went non-finite); 0 if it never does.
  virtual int64_t fallbacks() const { return 0; }
};

// Returns the baseline named `name`: "cv" (constant velocity), "linear" (the
// paper's EM-fitted constant-acceleration Kalman filter, our default
// reading) or one of the other Linear readings of docs/baselines.md:
// "linear-pykalman", "linear-paper", "linear-fixed-mean".
absl::StatusOr<std::unique_ptr<WindowPredictor>> MakeBaseline(
    const std::string& name);

// Where the predicted and the true points of one scene land on one mask.
struct MaskCounts {
  // The mask file, as the scene description names it.
  std::string mask;
  // Every point of every sample (all steps).
  predictor::PointClassCounts predicted;
  // Every true future point.
  predictor::PointClassCounts truth;
};

// The sample metrics of one predictor on one scene, or their unweighted mean
// over scenes (then the counts are sums). Shares are in [0, 1]; NaN means
// undefined (e.g. no mask, no window with two agents).
struct SampleFigures {
  // Best-of-K, one-sample errors, KDE-NLL and spread in each unit.
  predictor::SampleStats pixels;
  predictor::SampleStats metres;
  // Social GAN's collision share (metres): colliding (sample, pair of
  // agents) over all of them, in windows with >= 2 agents; for the truth,
  // the true futures as the one sample.
  double collisions_predicted = 0.0;
  double collisions_truth = 0.0;
  // Of the points inside the image, the share on non-walkable pixels of the
  // scene's walkable mask (values in its "negative" set).
  double non_walkable_predicted = 0.0;
  double non_walkable_truth = 0.0;
  // Of all points, the share whose pixel is outside the image.
  double outside_predicted = 0.0;
  double outside_truth = 0.0;
  // Of all points, the share on non-walkable pixels or outside the image
  // (outside counted as not walkable).
  double off_walkable_predicted = 0.0;
  double off_walkable_truth = 0.0;
};

// Errors of one predictor on one scene's split.
struct SceneErrors {
  std::string scene;
  // Table I: best-of-K per EvaluateOptions::best_of (single sample for K = 1).
  predictor::DisplacementStats pixels;
  predictor::DisplacementStats metres;
  int64_t windows = 0;
  // The sample metrics, from the same samples.
  SampleFigures samples;
  // The counts behind the collision shares.
  predictor::CollisionCounts collisions_predicted;
  predictor::CollisionCounts collisions_truth;
  // Point classes on every mask file of the scene's walkable label sources,
  // in the order listed; the first is the walkable mask of the non-walkable
  // shares. Empty without EvaluateOptions::data_root or mask sources.
  std::vector<MaskCounts> masks;
};

// Errors of one predictor over several scenes.
struct EvaluationResult {
  std::string model;
  std::string split;
  int num_samples = 1;
  std::vector<SceneErrors> scenes;
  // Unweighted mean over scenes (the paper's "Average" row).
  predictor::DisplacementStats average_pixels;
  predictor::DisplacementStats average_metres;
  SampleFigures average_samples;
  // EvaluateOptions::collision_distance_m of the collision shares.
  double collision_distance_m = 0.1;
  int64_t fallbacks = 0;
};

struct EvaluateOptions {
  WindowOptions windows;
  SplitOptions splits;
  Split split = Split::kTest;
  // Samples drawn per window; > 1 reports best-of-K.
  int num_samples = 1;
  // The rule of SceneErrors::pixels / metres (Table I); the sample metrics
  // report both rules whatever this says.
  predictor::BestOfK best_of = predictor::BestOfK::kPerAgent;
  // Root the scenes' label masks are read from (the --data-root); empty =
  // no mask figures (the non-walkable shares are NaN).
  std::string data_root;
  // Two agents closer than this (metres) at one step collide. Default: 0.1,
  // Social GAN's.
  double collision_distance_m = 0.1;
};

// Evaluates `model` on the chosen split of every scene in `scenes`. With a
// data root, reads each scene's walkable label masks (maps/labels.h sources
// of kind "mask", cropped to the reference image like BuildLabels); NOT_FOUND
// or INVALID_ARGUMENT names a mask that cannot be read or is too small.
absl::StatusOr<EvaluationResult> Evaluate(WindowPredictor& model,
                                          const std::vector<SceneData>& scenes,
                                          const EvaluateOptions& options);

// Formats results as the paper's Table I: one row per scene and an Average
// row, one column per model, "ADE / FDE" in pixels. With `metres` the cells
// are metres instead.
std::string FormatTable(const std::vector<EvaluationResult>& results,
                        bool metres);

// Same table as Markdown.
std::string FormatMarkdownTable(const std::vector<EvaluationResult>& results,
                                bool metres);

// Formats the sample metrics as Markdown: a table per unit (pixels, metres)
// with one row per model and scene plus an Average row per model (K,
// minADE / minFDE per agent and per window, one-sample ADE / FDE, KDE-NLL,
// spread), a table of non-walkable, outside-the-image and collision shares
// (predicted / truth), and, where a scene has more than one walkable mask
// (UCY's semantic.png), the share of points per class of the others.
std::string FormatSampleMarkdown(const std::vector<EvaluationResult>& results);

// Returns the results as JSON (Table I figures and the sample metrics;
// NaN is written as null).
// Recomputes the averages of `result` from its scenes (after scenes of
// several evaluations were gathered into one result).
void AverageOverScenes(EvaluationResult& result);

nlohmann::json ResultsToJson(const std::vector<EvaluationResult>& results);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_EVALUATE_H_
