// Scene-description JSON (trainer/scene_spec.h ParseSceneFile), and the
// label specification every accepted scene carries (maps/labels.h
// ParseLabelSpec).
#include <string>

#include "fuzz/fuzz_util.h"
#include "maps/labels.h"
#include "trainer/scene_spec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const auto scenes = dcm::trainer::ParseSceneFile(text, "fuzz.json");
  if (!scenes.ok()) return 0;
  for (const auto& scene : *scenes) {
    if (!scene.labels.is_null()) (void)dcm::maps::ParseLabelSpec(scene.labels);
  }
  return 0;
}
