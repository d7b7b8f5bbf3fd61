// Polygon-label JSON (maps/polygons.h ParsePolygonAnnotation): what an
// UploadScene with LABEL_FORMAT_POLYGONS_JSON sends. An accepted annotation
// survives its own text form (PolygonAnnotationToString) unchanged, and
// rasterises when its image is small.
#include <nlohmann/json.hpp>
#include <string>

#include "fuzz/fuzz_util.h"
#include "maps/polygons.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const nlohmann::json j = nlohmann::json::parse(data, data + size, nullptr, false);
  if (j.is_discarded()) return 0;
  const auto a = dcm::maps::ParsePolygonAnnotation(j, "fuzz.json");
  if (!a.ok()) return 0;
  const std::string text = dcm::maps::PolygonAnnotationToString(*a);
  const auto again = dcm::maps::ParsePolygonAnnotation(
      nlohmann::json::parse(text, nullptr, false), "again.json");
  DCM_FUZZ_CHECK(again.ok());
  DCM_FUZZ_CHECK(*again == *a);
  if (a->image_size.area() <= 256 * 256 && a->walkable.has_value()) {
    (void)dcm::maps::RasterisePolygons(a->walkable->positive, a->image_size);
  }
  return 0;
}
