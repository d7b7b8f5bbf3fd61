#include "predictor/sample_selection.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/status.h"

namespace dcm::predictor {

absl::StatusOr<int> CountOffGround(const GroundImage& ground,
                                   const Trajectory& trajectory) {
  if (ground.width < 1 || ground.height < 1 ||
      ground.off.size() != static_cast<size_t>(ground.width) *
                                      static_cast<size_t>(ground.height)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ground image ", ground.width, "x", ground.height,
                     " with ", ground.off.size(), " values"));
  }
  int off = 0;
  for (size_t t = 0; t < trajectory.size(); ++t) {
    const Point2& p = trajectory[t];
    if (!IsFinite(p)) {
      return absl::InvalidArgumentError(
          absl::StrCat("non-finite candidate point at step ", t));
    }
    const double col = std::floor(p.x + 0.5);
    const double row = std::floor(p.y + 0.5);
    if (col < 0 || row < 0 || col >= ground.width ||
        row >= ground.height) {
      ++off;
      continue;
    }
    const size_t index =
        static_cast<size_t>(row) * ground.width + static_cast<size_t>(col);
    if (ground.off[index] != 0) ++off;
  }
  return off;
}

absl::StatusOr<std::vector<int>> SelectOnGround(
    const GroundImage& ground, absl::Span<const Trajectory> candidates,
    int k, bool keep_first) {
  const int m = static_cast<int>(candidates.size());
  if (k < 1 || k > m) {
    return absl::InvalidArgumentError(
        absl::StrCat("select ", k, " of ", m, " candidates"));
  }
  std::vector<std::pair<int, int>> ranked;  // (off count, index)
  ranked.reserve(m);
  for (int i = 0; i < m; ++i) {
    ASSIGN_OR_RETURN(const int off, CountOffGround(ground, candidates[i]));
    if (i > 0 || !keep_first) ranked.emplace_back(off, i);
  }
  std::vector<int> kept;
  kept.reserve(k);
  if (keep_first) kept.push_back(0);
  const int rest = k - static_cast<int>(kept.size());
  std::partial_sort(ranked.begin(), ranked.begin() + rest, ranked.end());
  for (int i = 0; i < rest; ++i) kept.push_back(ranked[i].second);
  return kept;
}

absl::StatusOr<std::vector<std::vector<Trajectory>>> SelectEachAgentOnGround(
    const GroundImage& ground, std::vector<std::vector<Trajectory>> samples,
    int k, bool keep_first) {
  const size_t draws = samples.size();
  const size_t agents = draws == 0 ? 0 : samples[0].size();
  for (const auto& s : samples) {
    if (s.size() != agents) {
      return absl::InvalidArgumentError(
          absl::StrCat("candidates of ", s.size(), " and ", agents, " agents"));
    }
  }
  std::vector<std::vector<Trajectory>> kept(k > 0 ? k : 0);
  std::vector<Trajectory> candidates(draws);
  for (size_t b = 0; b < agents; ++b) {
    for (size_t m = 0; m < draws; ++m) candidates[m] = std::move(samples[m][b]);
    ASSIGN_OR_RETURN(const std::vector<int> order,
                     SelectOnGround(ground, candidates, k, keep_first));
    for (int i = 0; i < k; ++i)
      kept[i].push_back(std::move(candidates[order[i]]));
  }
  return kept;
}

}  // namespace dcm::predictor
