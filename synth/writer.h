// Text formats of a written scene (internal to dcm::synth).
#ifndef DCM_SYNTH_WRITER_H_
#define DCM_SYNTH_WRITER_H_

#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "synth/synth.h"

namespace dcm::synth {

// Returns obsmat.txt: one row per (frame, agent), sorted by frame then id,
// eight "%16.7e" columns `frame ped x z y vx vz vy` (z = vz = 0). Velocities
// are central differences of the positions (one-sided at the ends, 0 for a
// single point), in m/s.
std::string FormatObsmat(const Scene& scene);

// Returns H.txt: the three rows of scene.world_from_row_col, "%16.7e" each.
std::string FormatHomography(const Scene& scene);

// Returns the scenes.json text with `scene`'s entry added to `existing` (the
// current file content, if any), replacing an entry of the same name and
// keeping the others in order. FAILED_PRECONDITION if `existing` is not a
// JSON object with a "scenes" array.
absl::StatusOr<std::string> MergeScenesJson(
    const std::optional<std::string>& existing, const Scene& scene);

// Rounds `v` to what "%16.7e" prints, so in-memory values equal the file's.
double RoundAsPrinted(double v);

}  // namespace dcm::synth

#endif  // DCM_SYNTH_WRITER_H_
