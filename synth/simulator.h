// Agent dynamics of the synthetic scene (internal to dcm::synth).
#ifndef DCM_SYNTH_SIMULATOR_H_
#define DCM_SYNTH_SIMULATOR_H_

#include <vector>

#include "common/geometry.h"
#include "common/rng.h"
#include "synth/layout.h"
#include "synth/options.h"

namespace dcm::synth {

// One agent as annotated: a position for every annotated frame from its
// first to its last, without gaps.
struct SimTrack {
  // Annotated frame index of positions[0] (0 = first annotated frame).
  int first_frame = 0;
  // Scene metres (see layout.h), annotation noise included.
  std::vector<Point2> positions;
  // Node indices of where the agent entered (or started, during warm-up) and
  // where it was heading when it left (the door if it turned in).
  int origin = -1;
  int destination = -1;
};

// Simulates options.warmup_frames + options.num_frames frames of traffic on
// `layout` and returns every agent present in at least one annotated frame,
// ordered by first frame, then by entry. Agents alive at the end are cut
// there. Unless options.spawn_rate is 0, every annotated frame has at least
// one agent (an entrance spawns one when the scene would be empty).
// `options` must be valid (ValidateOptions). Draws only from `rng`.
std::vector<SimTrack> Simulate(const Options& options, const Layout& layout,
                               Rng& rng);

}  // namespace dcm::synth

#endif  // DCM_SYNTH_SIMULATOR_H_
