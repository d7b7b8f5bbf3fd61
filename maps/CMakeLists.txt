# maps: reference images (temporal median), semantic label layers, renders.
add_library(dcm_maps
  background.cc
  label_spec.cc
  labels.cc
  polygons.cc
  render.cc
)
add_library(dcm::maps ALIAS dcm_maps)
target_include_directories(dcm_maps PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_maps
  PUBLIC dcm::common dcm::opencv nlohmann_json::nlohmann_json absl::status absl::statusor
  PRIVATE absl::strings absl::str_format)
if(DCM_HAVE_VIDEOIO)
  target_link_libraries(dcm_maps PRIVATE dcm::opencv_videoio)
endif()
dcm_target_warnings(dcm_maps)

if(DCM_BUILD_TESTS)
  set(_maps_test_deps dcm::maps absl::strings)
  if(DCM_HAVE_VIDEOIO)
    list(APPEND _maps_test_deps dcm::opencv_videoio)
  endif()
  dcm_add_test(NAME maps_test
    SOURCES background_test.cc labels_test.cc polygons_test.cc render_test.cc
            ethucy_labels_test.cc
    DEPS ${_maps_test_deps})
  dcm_target_warnings(maps_test)
endif()
