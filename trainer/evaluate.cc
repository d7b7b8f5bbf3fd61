#include "trainer/evaluate.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/status.h"
#include "predictor/constant_velocity.h"
#include "predictor/linear_predictor.h"

namespace dcm::trainer {
namespace {

using predictor::Trajectory;
using Samples = std::vector<std::vector<Trajectory>>;

class ConstantVelocityModel final : public WindowPredictor {
 public:
  std::string name() const override { return "cv"; }
  absl::StatusOr<Samples> Predict(
      const SceneData&, const std::vector<std::vector<Point2>>& observed,
      int pred_len, int) override {
    Samples samples(1);
    for (const auto& obs : observed) {
      ASSIGN_OR_RETURN(Trajectory t,
                       predictor::PredictConstantVelocity(obs, pred_len));
      samples[0].push_back(std::move(t));
    }
    return samples;
  }
};

class LinearModel final : public WindowPredictor {
 public:
  LinearModel(std::string name, predictor::LinearPredictor predictor)
      : name_(std::move(name)), predictor_(std::move(predictor)) {}
  std::string name() const override { return name_; }
  absl::StatusOr<Samples> Predict(
      const SceneData&, const std::vector<std::vector<Point2>>& observed,
      int pred_len, int) override {
    Samples samples(1);
    for (const auto& obs : observed) {
      ASSIGN_OR_RETURN(predictor::LinearPrediction p,
                       predictor_.Predict(obs, pred_len));
      if (p.fell_back) ++fallbacks_;
      samples[0].push_back(std::move(p.points));
    }
    return samples;
  }
  int64_t fallbacks() const override { return fallbacks_; }

 private:
  const std::string name_;
  const predictor::LinearPredictor predictor_;
  int64_t fallbacks_ = 0;
};

predictor::DisplacementStats MeanOf(
    const std::vector<predictor::DisplacementStats>& stats) {
  predictor::DisplacementStats mean;
  for (const auto& s : stats) {
    mean.ade += s.ade;
    mean.fde += s.fde;
    mean.count += s.count;
  }
  if (!stats.empty()) {
    mean.ade /= static_cast<double>(stats.size());
    mean.fde /= static_cast<double>(stats.size());
  }
  return mean;
}

std::string Cell(const predictor::DisplacementStats& s) {
  return absl::StrFormat("%.2f / %.2f", s.ade, s.fde);
}

nlohmann::json StatsJson(const predictor::DisplacementStats& s) {
  return {{"ade", s.ade}, {"fde", s.fde}, {"agents", s.count}};
}

}  // namespace

absl::StatusOr<std::unique_ptr<WindowPredictor>> MakeBaseline(
    const std::string& name) {
  if (name == "cv") return std::make_unique<ConstantVelocityModel>();
  using Options = predictor::LinearPredictor::Options;
  // The Linear variants of docs/baselines.md; "linear" is the default (c).
  const std::pair<const char*, Options> variants[] = {
      {"linear", Options{}},
      {"linear-pykalman", Options::PykalmanDefaults()},
      {"linear-paper", Options::PaperReading()},
      {"linear-fixed-mean",
       Options::FirstObservations(/*learn_initial_mean=*/false)},
  };
  for (const auto& [variant, options] : variants) {
    if (name != variant) continue;
    ASSIGN_OR_RETURN(predictor::LinearPredictor p,
                     predictor::LinearPredictor::Create(options));
    return std::make_unique<LinearModel>(name, std::move(p));
  }
  return absl::InvalidArgumentError(
      absl::StrCat("--model: unknown model '", name,
                   "' (known: cv, linear, linear-pykalman, linear-paper, "
                   "linear-fixed-mean)"));
}

absl::StatusOr<EvaluationResult> Evaluate(WindowPredictor& model,
                                          const std::vector<SceneData>& scenes,
                                          const EvaluateOptions& options) {
  if (options.num_samples < 1)
    return absl::InvalidArgumentError("num_samples must be >= 1");
  EvaluationResult result;
  result.model = model.name();
  result.split = SplitName(options.split);
  result.num_samples = options.num_samples;
  const int obs_len = options.windows.obs_len;
  const int pred_len = options.windows.pred_len;
  std::vector<predictor::DisplacementStats> pixel_stats, metre_stats;
  for (const SceneData& scene : scenes) {
    const SplitWindows split =
        SplitByTime(scene, MakeWindows(scene, options.windows), options.splits,
                    options.windows);
    const std::vector<Window>& windows = split[options.split];
    predictor::DisplacementAccumulator pixels, metres;
    for (const Window& w : windows) {
      std::vector<std::vector<Point2>> observed;
      std::vector<Trajectory> truth_px, truth_m;
      for (const AgentWindow& a : w.agents) {
        observed.emplace_back(a.pixel.begin(), a.pixel.begin() + obs_len);
        truth_px.emplace_back(a.pixel.begin() + obs_len, a.pixel.end());
        truth_m.emplace_back(a.world.begin() + obs_len, a.world.end());
      }
      ASSIGN_OR_RETURN(Samples samples, model.Predict(scene, observed, pred_len,
                                                      options.num_samples));
      // Metre errors: the predicted pixels mapped through the homography.
      Samples samples_m = samples;
      for (auto& sample : samples_m) {
        for (Trajectory& t : sample) {
          for (Point2& p : t) p = scene.homography.PixelToWorld(p);
        }
      }
      RETURN_IF_ERROR(pixels.AddBestOfK(samples, truth_px, options.best_of));
      RETURN_IF_ERROR(metres.AddBestOfK(samples_m, truth_m, options.best_of));
    }
    SceneErrors errors;
    errors.scene = scene.spec.name;
    errors.pixels = pixels.Stats();
    errors.metres = metres.Stats();
    errors.windows = static_cast<int64_t>(windows.size());
    if (errors.pixels.count == 0) {
      return absl::FailedPreconditionError(
          absl::StrCat("scene '", scene.spec.name, "' has no ", result.split,
                       " windows to evaluate"));
    }
    pixel_stats.push_back(errors.pixels);
    metre_stats.push_back(errors.metres);
    result.scenes.push_back(std::move(errors));
  }
  result.average_pixels = MeanOf(pixel_stats);
  result.average_metres = MeanOf(metre_stats);
  result.fallbacks = model.fallbacks();
  return result;
}

std::string FormatTable(const std::vector<EvaluationResult>& results,
                        bool metres) {
  if (results.empty()) return "";
  std::string out = absl::StrFormat("%-10s", "Sequence");
  for (const auto& r : results) out += absl::StrFormat(" | %17s", r.model);
  out += "\n" + std::string(10 + 20 * results.size(), '-') + "\n";
  for (size_t s = 0; s < results[0].scenes.size(); ++s) {
    out += absl::StrFormat("%-10s", results[0].scenes[s].scene);
    for (const auto& r : results) {
      out += absl::StrFormat(
          " | %17s", Cell(metres ? r.scenes[s].metres : r.scenes[s].pixels));
    }
    out += "\n";
  }
  out += absl::StrFormat("%-10s", "Average");
  for (const auto& r : results) {
    out += absl::StrFormat(" | %17s",
                           Cell(metres ? r.average_metres : r.average_pixels));
  }
  return out + "\n";
}

std::string FormatMarkdownTable(const std::vector<EvaluationResult>& results,
                                bool metres) {
  if (results.empty()) return "";
  std::string out = "| Sequence |";
  std::string rule = "|---|";
  for (const auto& r : results) {
    out += absl::StrCat(" ", r.model, " |");
    rule += "---|";
  }
  out += "\n" + rule + "\n";
  for (size_t s = 0; s < results[0].scenes.size(); ++s) {
    out += absl::StrCat("| ", results[0].scenes[s].scene, " |");
    for (const auto& r : results) {
      out += absl::StrCat(
          " ", Cell(metres ? r.scenes[s].metres : r.scenes[s].pixels), " |");
    }
    out += "\n";
  }
  out += "| **Average** |";
  for (const auto& r : results) {
    out += absl::StrCat(" ", Cell(metres ? r.average_metres : r.average_pixels),
                        " |");
  }
  return out + "\n";
}

nlohmann::json ResultsToJson(const std::vector<EvaluationResult>& results) {
  nlohmann::json models = nlohmann::json::array();
  for (const auto& r : results) {
    nlohmann::json m;
    m["model"] = r.model;
    m["split"] = r.split;
    m["num_samples"] = r.num_samples;
    m["fallbacks"] = r.fallbacks;
    for (const auto& s : r.scenes) {
      m["scenes"][s.scene] = {{"pixels", StatsJson(s.pixels)},
                              {"metres", StatsJson(s.metres)},
                              {"windows", s.windows}};
    }
    m["average"] = {{"pixels", StatsJson(r.average_pixels)},
                    {"metres", StatsJson(r.average_metres)}};
    models.push_back(m);
  }
  return {{"units", "ADE/FDE; pixels and metres"}, {"models", models}};
}

}  // namespace dcm::trainer
