// The evaluation harness: predicts every agent of every window of a split and
// reports ADE / FDE in pixels (the paper's Table I units) and metres, per
// scene and as the unweighted average over scenes.
#ifndef DCM_TRAINER_EVALUATE_H_
#define DCM_TRAINER_EVALUATE_H_

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "predictor/metrics.h"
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

// Errors of one predictor on one scene's split.
struct SceneErrors {
  std::string scene;
  predictor::DisplacementStats pixels;
  predictor::DisplacementStats metres;
  int64_t windows = 0;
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
  int64_t fallbacks = 0;
};

struct EvaluateOptions {
  WindowOptions windows;
  SplitOptions splits;
  Split split = Split::kTest;
  // Samples drawn per window; > 1 reports best-of-K.
  int num_samples = 1;
  predictor::BestOfK best_of = predictor::BestOfK::kPerAgent;
};

// Evaluates `model` on the chosen split of every scene in `scenes`.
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

// Returns the results as JSON.
nlohmann::json ResultsToJson(const std::vector<EvaluationResult>& results);

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_EVALUATE_H_
