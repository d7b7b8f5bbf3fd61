#include "trainer/plots.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_format.h"
#include "maps/render.h"

namespace dcm::trainer {
namespace {

constexpr int kWidth = 720;
constexpr int kPanelHeight = 150;
constexpr int kMarginLeft = 70;
constexpr int kMarginRight = 20;
constexpr int kTitleHeight = 30;

void DrawPanel(cv::Mat& canvas, int top, const Series& s, size_t max_len) {
  const cv::Scalar axis(90, 90, 90), line(200, 120, 30), text(30, 30, 30);
  const int left = kMarginLeft, right = kWidth - kMarginRight;
  const int y0 = top + 20, y1 = top + kPanelHeight - 20;
  cv::rectangle(canvas, {left, y0}, {right, y1}, axis, 1);
  double lo = INFINITY, hi = -INFINITY;
  double last = NAN;
  for (double v : s.values) {
    if (!std::isfinite(v)) continue;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
    last = v;
  }
  cv::putText(canvas, absl::StrFormat("%s (last %.4g)", s.name, last),
              {left + 6, top + 14}, cv::FONT_HERSHEY_SIMPLEX, 0.45, text, 1,
              cv::LINE_AA);
  if (!std::isfinite(lo)) return;
  if (hi - lo < 1e-12) {
    hi += 0.5;
    lo -= 0.5;
  }
  cv::putText(canvas, absl::StrFormat("%.3g", hi), {4, y0 + 10},
              cv::FONT_HERSHEY_SIMPLEX, 0.4, text, 1, cv::LINE_AA);
  cv::putText(canvas, absl::StrFormat("%.3g", lo), {4, y1},
              cv::FONT_HERSHEY_SIMPLEX, 0.4, text, 1, cv::LINE_AA);
  const double dx =
      max_len > 1 ? static_cast<double>(right - left) / (max_len - 1) : 0.0;
  std::vector<cv::Point> points;
  for (size_t i = 0; i < s.values.size(); ++i) {
    if (!std::isfinite(s.values[i])) continue;
    const double t = (s.values[i] - lo) / (hi - lo);
    points.emplace_back(static_cast<int>(left + dx * i),
                        static_cast<int>(y1 - t * (y1 - y0)));
  }
  if (points.size() == 1) cv::circle(canvas, points[0], 2, line, cv::FILLED);
  cv::polylines(canvas, points, false, line, 2, cv::LINE_AA);
}

}  // namespace

absl::Status WriteLinePlots(const std::string& path, const std::string& title,
                            const std::vector<Series>& series) {
  if (series.empty()) return absl::InvalidArgumentError("no series to plot");
  size_t max_len = 0;
  for (const Series& s : series) max_len = std::max(max_len, s.values.size());
  cv::Mat canvas(
      kTitleHeight + kPanelHeight * static_cast<int>(series.size()) + 20,
      kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(canvas, title, {kMarginLeft, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.55,
              {0, 0, 0}, 1, cv::LINE_AA);
  for (size_t i = 0; i < series.size(); ++i) {
    DrawPanel(canvas, kTitleHeight + kPanelHeight * static_cast<int>(i),
              series[i], max_len);
  }
  cv::putText(canvas,
              absl::StrFormat("x: 0 .. %d", static_cast<int>(max_len) - 1),
              {kMarginLeft, canvas.rows - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
              {60, 60, 60}, 1, cv::LINE_AA);
  return maps::WritePng(path, canvas);
}

absl::StatusOr<cv::Mat> PrincipalComponentsImage(const std::vector<float>& data,
                                                 int channels, int rows,
                                                 int cols) {
  if (channels <= 0 || rows <= 0 || cols <= 0 ||
      data.size() != static_cast<size_t>(channels) * rows * cols) {
    return absl::InvalidArgumentError(
        absl::StrFormat("map data has %d values, expected %d x %d x %d",
                        data.size(), channels, rows, cols));
  }
  const int n = rows * cols;
  Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic,
                                 Eigen::RowMajor>>
      raw(data.data(), channels, n);
  Eigen::MatrixXd x = raw.cast<double>().transpose();  // [n, channels]
  x.rowwise() -= x.colwise().mean();
  const Eigen::MatrixXd cov = (x.transpose() * x) / std::max(1, n - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  const int k = std::min(3, channels);
  // Eigenvalues ascend: the last k columns are the leading components.
  const Eigen::MatrixXd components =
      eig.eigenvectors().rightCols(k).rowwise().reverse();
  const Eigen::MatrixXd projected = x * components;  // [n, k]
  cv::Mat image(rows, cols, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int c = 0; c < k; ++c) {
    const double lo = projected.col(c).minCoeff(),
                 hi = projected.col(c).maxCoeff();
    const double range = hi - lo > 1e-12 ? hi - lo : 1.0;
    for (int i = 0; i < n; ++i) {
      const double v = (projected(i, c) - lo) / range * 255.0;
      // Component 0 -> red (BGR index 2), 1 -> green, 2 -> blue.
      image.at<cv::Vec3b>(i / cols, i % cols)[2 - c] =
          cv::saturate_cast<uint8_t>(v);
    }
  }
  return image;
}

}  // namespace dcm::trainer
