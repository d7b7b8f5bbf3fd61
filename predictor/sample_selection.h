// Scene-compliant sample selection: of M candidate samples of one agent,
// keep the K that leave walkable ground least often. With a ground image
// that marks the pixels a pedestrian cannot stand on (decoded from a learned
// context map, or from label layers), this is rejection sampling with a cap:
// candidates whose every point is on walkable ground are kept in the order
// they were drawn, and when fewer than K are, the rest are filled with the
// candidates with the fewest points off it. No LibTorch.
#ifndef DCM_PREDICTOR_SAMPLE_SELECTION_H_
#define DCM_PREDICTOR_SAMPLE_SELECTION_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "predictor/metrics.h"

namespace dcm::predictor {

// Where a pedestrian cannot stand: off[r * width + c] != 0 for the pixel
// of column c, row r. One byte per pixel (a server may hold one per map).
struct GroundImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> off;
};

// Returns the number of points of `trajectory` (pixels) that are off ground:
// on a pixel `ground` marks, or outside the image.
// A point falls on the pixel of CountPointClasses (nearest centre).
// INVALID_ARGUMENT if the image is empty or mis-sized or a point is not
// finite.
absl::StatusOr<int> CountOffGround(const GroundImage& ground,
                                   const Trajectory& trajectory);

// Returns the indices (into `candidates`, one agent's samples) of the `k`
// to keep, in output order: with `keep_first`, candidate 0 first whatever
// its count (the mode, a point prediction that selection must not change);
// then the other candidates by ascending CountOffGround, ties in index
// order. INVALID_ARGUMENT if k < 1 or k > candidates.size(), or as
// CountOffGround.
absl::StatusOr<std::vector<int>> SelectOnGround(
    const GroundImage& ground, absl::Span<const Trajectory> candidates,
    int k, bool keep_first);

// SelectOnGround for every agent of one window: samples[m][b] is candidate m
// of agent b (sample-major, as the generator returns them; every agent has
// the same number of candidates). Returns kept[i][b], the i-th sample
// SelectOnGround keeps for agent b. Errors as SelectOnGround.
absl::StatusOr<std::vector<std::vector<Trajectory>>> SelectEachAgentOnGround(
    const GroundImage& ground, std::vector<std::vector<Trajectory>> samples,
    int k, bool keep_first);

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_SAMPLE_SELECTION_H_
