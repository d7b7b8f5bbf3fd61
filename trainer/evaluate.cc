#include "trainer/evaluate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/status.h"
#include "maps/labels.h"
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

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// One mask file of a scene's walkable label sources, as a class image.
struct SceneMask {
  std::string path;  // As the scene description names it.
  predictor::ClassImage image;
  // Values that mean "not walkable": the negative set of the first source
  // naming this file.
  maps::ValueSet negative;
};

// Returns the distinct mask files of the scene's walkable label sources, in
// the order listed, cropped to the reference image's top-left part (the rule
// of maps::BuildLabels). Nothing without a data root.
absl::StatusOr<std::vector<SceneMask>> LoadWalkableMasks(
    const SceneData& scene, const std::string& data_root) {
  std::vector<SceneMask> masks;
  if (data_root.empty()) return masks;
  ASSIGN_OR_RETURN(const maps::LabelSpec spec,
                   maps::ParseLabelSpec(scene.spec.labels));
  for (const maps::LabelSource& source : spec.walkable) {
    if (source.kind != maps::LabelSource::Kind::kMask) continue;
    if (std::any_of(masks.begin(), masks.end(), [&](const SceneMask& m) {
          return m.path == source.path;
        })) {
      continue;
    }
    const std::string file = Resolve(data_root, source.path);
    const cv::Mat mask = cv::imread(file, cv::IMREAD_UNCHANGED);
    if (mask.empty()) {
      return absl::NotFoundError(absl::StrCat("scene '", scene.spec.name,
                                              "': cannot read mask ", file));
    }
    if (mask.channels() != 1 ||
        (mask.depth() != CV_8U && mask.depth() != CV_16U)) {
      return absl::InvalidArgumentError(
          absl::StrCat("mask ", file, " must be single-channel 8 or 16 bit"));
    }
    if (mask.cols < scene.image_width || mask.rows < scene.image_height) {
      return absl::InvalidArgumentError(
          absl::StrCat("mask ", file, " is ", mask.cols, "x", mask.rows,
                       ", smaller than the reference image ", scene.image_width,
                       "x", scene.image_height));
    }
    SceneMask m{source.path,
                {scene.image_width, scene.image_height, {}},
                source.negative};
    m.image.values.reserve(static_cast<size_t>(scene.image_width) *
                           scene.image_height);
    for (int r = 0; r < scene.image_height; ++r) {
      for (int c = 0; c < scene.image_width; ++c) {
        m.image.values.push_back(mask.depth() == CV_8U
                                     ? mask.at<uint8_t>(r, c)
                                     : mask.at<uint16_t>(r, c));
      }
    }
    masks.push_back(std::move(m));
  }
  return masks;
}

// Returns the share of the inside points whose class is in `values`, or NaN
// if no point is inside.
double InsideShareOf(const predictor::PointClassCounts& counts,
                     const maps::ValueSet& values) {
  if (counts.inside() == 0) return kNaN;
  int64_t n = 0;
  for (const auto& [value, count] : counts.by_class) {
    if (values.Contains(value)) n += count;
  }
  return static_cast<double>(n) / static_cast<double>(counts.inside());
}

// Returns the share of all points that are outside the image or on a pixel
// whose class is in `values`, or NaN if there are no points.
double OffShareOf(const predictor::PointClassCounts& counts,
                  const maps::ValueSet& values) {
  if (counts.points == 0) return kNaN;
  int64_t n = counts.outside;
  for (const auto& [value, count] : counts.by_class) {
    if (values.Contains(value)) n += count;
  }
  return static_cast<double>(n) / static_cast<double>(counts.points);
}

double Mean(const std::vector<double>& values) {
  if (values.empty()) return kNaN;
  double sum = 0.0;
  for (double v : values) sum += v;
  return sum / static_cast<double>(values.size());
}

// The unweighted mean over scenes of `stats`; counts are summed, the sample
// counts are the extremes.
predictor::SampleStats MeanOfSampleStats(
    const std::vector<predictor::SampleStats>& stats) {
  predictor::SampleStats mean;
  std::vector<predictor::DisplacementStats> per_agent, per_window, single;
  std::vector<double> nll, floored, spread;
  for (const predictor::SampleStats& s : stats) {
    mean.agents += s.agents;
    mean.min_samples = mean.min_samples == 0
                           ? s.min_samples
                           : std::min(mean.min_samples, s.min_samples);
    mean.max_samples = std::max(mean.max_samples, s.max_samples);
    mean.kde_degenerate_agents += s.kde_degenerate_agents;
    per_agent.push_back(s.min_per_agent);
    per_window.push_back(s.min_per_window);
    single.push_back(s.single_sample);
    nll.push_back(s.kde_nll);
    floored.push_back(s.kde_nll_floored);
    spread.push_back(s.spread);
  }
  mean.min_per_agent = MeanOf(per_agent);
  mean.min_per_window = MeanOf(per_window);
  mean.single_sample = MeanOf(single);
  mean.kde_nll = Mean(nll);
  mean.kde_nll_floored = Mean(floored);
  mean.spread = Mean(spread);
  return mean;
}

SampleFigures MeanOfSampleFigures(const std::vector<SampleFigures>& figures) {
  std::vector<predictor::SampleStats> pixels, metres;
  constexpr int kShares = 8;
  std::vector<double> shares[kShares];
  for (const SampleFigures& f : figures) {
    pixels.push_back(f.pixels);
    metres.push_back(f.metres);
    const double values[kShares] = {
        f.collisions_predicted,   f.collisions_truth,  f.non_walkable_predicted,
        f.non_walkable_truth,     f.outside_predicted, f.outside_truth,
        f.off_walkable_predicted, f.off_walkable_truth};
    for (int i = 0; i < kShares; ++i) shares[i].push_back(values[i]);
  }
  SampleFigures mean;
  mean.pixels = MeanOfSampleStats(pixels);
  mean.metres = MeanOfSampleStats(metres);
  mean.collisions_predicted = Mean(shares[0]);
  mean.collisions_truth = Mean(shares[1]);
  mean.non_walkable_predicted = Mean(shares[2]);
  mean.non_walkable_truth = Mean(shares[3]);
  mean.outside_predicted = Mean(shares[4]);
  mean.outside_truth = Mean(shares[5]);
  mean.off_walkable_predicted = Mean(shares[6]);
  mean.off_walkable_truth = Mean(shares[7]);
  return mean;
}

nlohmann::json SampleStatsJson(const predictor::SampleStats& s) {
  return {{"min_per_agent", StatsJson(s.min_per_agent)},
          {"min_per_window", StatsJson(s.min_per_window)},
          {"single_sample", StatsJson(s.single_sample)},
          {"kde_nll", s.kde_nll},
          {"kde_nll_floored", s.kde_nll_floored},
          {"kde_degenerate_agents", s.kde_degenerate_agents},
          {"spread", s.spread}};
}

nlohmann::json PredictedTruth(double predicted, double truth) {
  return {{"predicted", predicted}, {"truth", truth}};
}

nlohmann::json SampleFiguresJson(const SampleFigures& f) {
  return {
      {"k_min", f.pixels.min_samples},
      {"k_max", f.pixels.max_samples},
      {"agents", f.pixels.agents},
      {"pixels", SampleStatsJson(f.pixels)},
      {"metres", SampleStatsJson(f.metres)},
      {"collisions",
       PredictedTruth(f.collisions_predicted, f.collisions_truth)},
      {"non_walkable",
       PredictedTruth(f.non_walkable_predicted, f.non_walkable_truth)},
      {"outside_image", PredictedTruth(f.outside_predicted, f.outside_truth)},
      {"off_walkable",
       PredictedTruth(f.off_walkable_predicted, f.off_walkable_truth)}};
}

nlohmann::json CollisionJson(const predictor::CollisionCounts& c) {
  return {{"pairs", c.pairs}, {"colliding", c.colliding}, {"share", c.share()}};
}

nlohmann::json ClassCountsJson(const predictor::PointClassCounts& c) {
  nlohmann::json classes = nlohmann::json::object();
  for (const auto& [value, n] : c.by_class)
    classes[std::to_string(value)] = c.InsideShare(value);
  return {{"points", c.points},
          {"outside", c.outside},
          {"outside_share", c.OutsideShare()},
          {"class_shares", classes}};
}

std::string Number(double v) {
  return std::isnan(v) ? "n/a" : absl::StrFormat("%.2f", v);
}

std::string PairCell(const predictor::DisplacementStats& s) {
  return absl::StrCat(Number(s.ade), " / ", Number(s.fde));
}

std::string Percent(double share) {
  return std::isnan(share) ? "n/a" : absl::StrFormat("%.2f%%", 100 * share);
}

std::string SharesCell(double predicted, double truth) {
  return absl::StrCat(Percent(predicted), " / ", Percent(truth));
}

std::string SamplesCell(const predictor::SampleStats& s) {
  return s.min_samples == s.max_samples
             ? absl::StrCat(s.max_samples)
             : absl::StrCat(s.min_samples, "-", s.max_samples);
}

std::string SampleRow(const std::string& model, const std::string& scene,
                      const predictor::SampleStats& s) {
  return absl::StrCat(
      "| ", model, " | ", scene, " | ", SamplesCell(s), " | ",
      PairCell(s.min_per_agent), " | ", PairCell(s.min_per_window), " | ",
      PairCell(s.single_sample), " | ", Number(s.kde_nll), " | ",
      Number(s.kde_nll_floored), " (", s.kde_degenerate_agents, " of ",
      s.agents, ") | ", Number(s.spread), " |\n");
}

std::string ComplianceRow(const std::string& model, const std::string& scene,
                          const SampleFigures& f) {
  return absl::StrCat(
      "| ", model, " | ", scene, " | ",
      SharesCell(f.non_walkable_predicted, f.non_walkable_truth), " | ",
      SharesCell(f.outside_predicted, f.outside_truth), " | ",
      SharesCell(f.off_walkable_predicted, f.off_walkable_truth), " | ",
      SharesCell(f.collisions_predicted, f.collisions_truth), " |\n");
}

}  // namespace

void AverageOverScenes(EvaluationResult& result) {
  std::vector<predictor::DisplacementStats> pixels, metres;
  std::vector<SampleFigures> samples;
  for (const SceneErrors& scene : result.scenes) {
    pixels.push_back(scene.pixels);
    metres.push_back(scene.metres);
    samples.push_back(scene.samples);
  }
  result.average_pixels = MeanOf(pixels);
  result.average_metres = MeanOf(metres);
  result.average_samples = MeanOfSampleFigures(samples);
}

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
  result.collision_distance_m = options.collision_distance_m;
  const int obs_len = options.windows.obs_len;
  const int pred_len = options.windows.pred_len;
  for (const SceneData& scene : scenes) {
    const SplitWindows split =
        SplitByTime(scene, MakeWindows(scene, options.windows), options.splits,
                    options.windows);
    const std::vector<Window>& windows = split[options.split];
    ASSIGN_OR_RETURN(const std::vector<SceneMask> masks,
                     LoadWalkableMasks(scene, options.data_root));
    SceneErrors errors;
    for (const SceneMask& mask : masks)
      errors.masks.push_back(MaskCounts{mask.path, {}, {}});
    predictor::DisplacementAccumulator pixels, metres;
    predictor::SampleAccumulator sample_pixels, sample_metres;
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
      RETURN_IF_ERROR(sample_pixels.AddWindow(samples, truth_px));
      RETURN_IF_ERROR(sample_metres.AddWindow(samples_m, truth_m));
      if (w.agents.size() >= 2) {
        ASSIGN_OR_RETURN(const predictor::CollisionCounts predicted,
                         predictor::CountCollisions(
                             samples_m, options.collision_distance_m));
        ASSIGN_OR_RETURN(const predictor::CollisionCounts truth,
                         predictor::CountCollisions(
                             Samples{truth_m}, options.collision_distance_m));
        errors.collisions_predicted += predicted;
        errors.collisions_truth += truth;
      }
      for (size_t m = 0; m < masks.size(); ++m) {
        for (const std::vector<Trajectory>& sample : samples) {
          ASSIGN_OR_RETURN(
              const predictor::PointClassCounts counts,
              predictor::CountPointClasses(masks[m].image, sample));
          errors.masks[m].predicted += counts;
        }
        ASSIGN_OR_RETURN(
            const predictor::PointClassCounts counts,
            predictor::CountPointClasses(masks[m].image, truth_px));
        errors.masks[m].truth += counts;
      }
    }
    errors.scene = scene.spec.name;
    errors.pixels = pixels.Stats();
    errors.metres = metres.Stats();
    errors.windows = static_cast<int64_t>(windows.size());
    if (errors.pixels.count == 0) {
      return absl::FailedPreconditionError(
          absl::StrCat("scene '", scene.spec.name, "' has no ", result.split,
                       " windows to evaluate"));
    }
    SampleFigures& f = errors.samples;
    f.pixels = sample_pixels.Stats();
    f.metres = sample_metres.Stats();
    f.collisions_predicted = errors.collisions_predicted.share();
    f.collisions_truth = errors.collisions_truth.share();
    f.non_walkable_predicted = f.non_walkable_truth = kNaN;
    f.outside_predicted = f.outside_truth = kNaN;
    f.off_walkable_predicted = f.off_walkable_truth = kNaN;
    if (!masks.empty()) {
      const MaskCounts& walkable = errors.masks[0];
      f.non_walkable_predicted =
          InsideShareOf(walkable.predicted, masks[0].negative);
      f.non_walkable_truth = InsideShareOf(walkable.truth, masks[0].negative);
      f.outside_predicted = walkable.predicted.OutsideShare();
      f.outside_truth = walkable.truth.OutsideShare();
      f.off_walkable_predicted =
          OffShareOf(walkable.predicted, masks[0].negative);
      f.off_walkable_truth = OffShareOf(walkable.truth, masks[0].negative);
    }
    result.scenes.push_back(std::move(errors));
  }
  AverageOverScenes(result);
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

std::string FormatSampleMarkdown(const std::vector<EvaluationResult>& results) {
  if (results.empty()) return "";
  std::string out;
  for (const bool metres : {false, true}) {
    absl::StrAppend(
        &out, "Sample metrics in ", metres ? "metres" : "pixels",
        " (K samples per agent; minimum per agent = Trajectron++, per window "
        "= Social GAN; KDE-NLL over the agents whose samples are not "
        "degenerate, floored: degenerate steps at the -20 floor)\n\n",
        "| Model | Sequence | K | minADE / minFDE per agent | minADE / "
        "minFDE per window | one sample ADE / FDE | KDE-NLL | KDE-NLL floored "
        "(degenerate agents) | spread |\n",
        "|---|---|---|---|---|---|---|---|---|\n");
    for (const EvaluationResult& r : results) {
      for (const SceneErrors& s : r.scenes) {
        absl::StrAppend(
            &out, SampleRow(r.model, s.scene,
                            metres ? s.samples.metres : s.samples.pixels));
      }
      absl::StrAppend(&out, SampleRow(r.model, "**Average**",
                                      metres ? r.average_samples.metres
                                             : r.average_samples.pixels));
    }
    out += "\n";
  }
  const double threshold =
      results[0].collision_distance_m;  // The same for every result.
  absl::StrAppend(
      &out,
      "Scene compliance, predicted (all samples and steps) / ground truth: "
      "points on non-walkable pixels of the walkable mask (of those inside "
      "the image), points outside the image, points off walkable ground (of "
      "all points; outside counted as off), and pairs of agents closer than ",
      threshold,
      " m at some step (of the (sample, pair) combinations in "
      "windows with two or more agents)\n\n",
      "| Model | Sequence | non-walkable | outside image | off walkable | "
      "collisions |\n",
      "|---|---|---|---|---|---|\n");
  for (const EvaluationResult& r : results) {
    for (const SceneErrors& s : r.scenes)
      absl::StrAppend(&out, ComplianceRow(r.model, s.scene, s.samples));
    absl::StrAppend(&out,
                    ComplianceRow(r.model, "**Average**", r.average_samples));
  }
  std::string classes;
  for (const EvaluationResult& r : results) {
    for (const SceneErrors& s : r.scenes) {
      for (size_t m = 1; m < s.masks.size(); ++m) {
        std::set<int> values;
        for (const auto& [v, n] : s.masks[m].predicted.by_class)
          values.insert(v);
        for (const auto& [v, n] : s.masks[m].truth.by_class) values.insert(v);
        std::string cell;
        for (int v : values) {
          absl::StrAppend(&cell, cell.empty() ? "" : ", ", v, ": ",
                          SharesCell(s.masks[m].predicted.InsideShare(v),
                                     s.masks[m].truth.InsideShare(v)));
        }
        absl::StrAppend(&classes, "| ", r.model, " | ", s.scene, " | ",
                        s.masks[m].mask, " | ", cell, " |\n");
      }
    }
  }
  if (!classes.empty()) {
    absl::StrAppend(
        &out,
        "\nPoints inside the image per class of the other walkable masks "
        "(class value: predicted / ground truth; UCY semantic.png: 0 not "
        "covered, 1 open ground, 2 border / kerb / planter, 3 obstacle)\n\n",
        "| Model | Sequence | mask | class shares |\n|---|---|---|---|\n",
        classes);
  }
  return out;
}

nlohmann::json ResultsToJson(const std::vector<EvaluationResult>& results) {
  nlohmann::json models = nlohmann::json::array();
  for (const auto& r : results) {
    nlohmann::json m;
    m["model"] = r.model;
    m["split"] = r.split;
    m["num_samples"] = r.num_samples;
    m["fallbacks"] = r.fallbacks;
    m["collision_distance_m"] = r.collision_distance_m;
    for (const auto& s : r.scenes) {
      nlohmann::json samples = SampleFiguresJson(s.samples);
      samples["collision_counts"] = {
          {"predicted", CollisionJson(s.collisions_predicted)},
          {"truth", CollisionJson(s.collisions_truth)}};
      samples["masks"] = nlohmann::json::array();
      for (const MaskCounts& mask : s.masks) {
        samples["masks"].push_back(
            {{"mask", mask.mask},
             {"predicted", ClassCountsJson(mask.predicted)},
             {"truth", ClassCountsJson(mask.truth)}});
      }
      m["scenes"][s.scene] = {{"pixels", StatsJson(s.pixels)},
                              {"metres", StatsJson(s.metres)},
                              {"windows", s.windows},
                              {"samples", samples}};
    }
    m["average"] = {{"pixels", StatsJson(r.average_pixels)},
                    {"metres", StatsJson(r.average_metres)},
                    {"samples", SampleFiguresJson(r.average_samples)}};
    models.push_back(m);
  }
  return {{"units", "ADE/FDE; pixels and metres"}, {"models", models}};
}

}  // namespace dcm::trainer
