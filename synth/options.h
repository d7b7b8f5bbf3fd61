// Options of the synthetic scene generator (see synth/synth.h and
// docs/synthetic.md).
#ifndef DCM_SYNTH_OPTIONS_H_
#define DCM_SYNTH_OPTIONS_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"

namespace dcm::synth {

// The location-specific rules of the scene. Turning one off keeps the layout,
// the images and the traffic but removes that rule, for ablations.
struct Behaviours {
  // Agents walking along the pavement past the doorway turn in with
  // probability `door_turn_probability`. Off: nobody turns in on the way
  // (agents whose destination is the door still use it).
  bool doorway = true;
  double door_turn_probability = 0.8;
  // The corridor is walked northwards only (from the bottom border up to the
  // pavement). Off: it is two-way and the bottom of it is also an exit.
  bool one_way_corridor = true;
  // Inside the slow zone (on the pavement, in front of the shop window) every
  // agent's preferred speed is scaled by `slow_factor`.
  bool slow_zone = true;
  double slow_factor = 0.4;
  // Every route crossing the plaza past the kiosk passes it on its south
  // (image-bottom) side. Off: each route takes the shorter side.
  bool kiosk_south = true;
  // Agents repel each other with a short-range social force.
  bool social = true;
};

// Everything a scene depends on. Same Options => byte-identical output.
struct Options {
  // Seed of every random choice (routes, speeds, noise, image texture).
  uint64_t seed = 1;
  // Scene name: the output sub-directory and the name in scenes.json.
  // Letters, digits, '_' and '-' only.
  std::string name = "synth";
  // Image size in pixels. The ground spans the pixel centres: (width - 1) /
  // pixels_per_metre by (height - 1) / pixels_per_metre metres. The layout, a
  // 16 m x 12 m design, is stretched to it per axis; each stretch must lie in
  // [0.75, 4] (at least 12 m x 9 m) and neither be over twice the other.
  int width = 320;
  int height = 240;
  double pixels_per_metre = 20.0;
  // Number of annotated frames written (after the warm-up).
  int num_frames = 2000;
  // Frame ids advance by this much per annotated frame (ETH/UCY use 10).
  int frame_step = 10;
  // Time between annotated frames.
  double seconds_per_step = 0.4;
  // Expected number of new agents per annotated frame, over all entrances.
  // Must lie in [0, 2]. Unless it is 0, an agent is added whenever the scene
  // would otherwise be empty, so every annotated frame id appears in
  // obsmat.txt (no pauses in the annotation).
  double spawn_rate = 0.25;
  // Frames simulated before the first annotated one, so the scene is
  // populated from frame 0. Agents alive then start mid-scene.
  int warmup_frames = 50;
  // Preferred walking speed: per agent, normal(mean, stddev) clamped to
  // [0.6, 2.0] m/s.
  double mean_speed = 1.3;
  double speed_stddev = 0.15;
  // Standard deviation (metres) of the annotation noise added to each
  // recorded position.
  double position_noise = 0.02;
  // How visible the slow zone is in reference.png: grey levels added to its
  // red channel (0 = invisible).
  int slow_zone_tint = 10;
  Behaviours behaviours;
};

// Returns INVALID_ARGUMENT naming the first field out of range, else OK.
absl::Status ValidateOptions(const Options& options);

}  // namespace dcm::synth

#endif  // DCM_SYNTH_OPTIONS_H_
