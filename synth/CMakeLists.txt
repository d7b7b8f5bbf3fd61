# synth: seeded generator of synthetic scenes in the real ETH/UCY formats.
add_library(dcm_synth
  layout.cc
  render.cc
  simulator.cc
  synth.cc
  writer.cc
)
add_library(dcm::synth ALIAS dcm_synth)
target_include_directories(dcm_synth PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_synth
  PUBLIC dcm::common dcm::opencv absl::status absl::statusor Eigen3::Eigen
  PRIVATE absl::strings absl::str_format nlohmann_json::nlohmann_json)
dcm_target_warnings(dcm_synth)


if(DCM_BUILD_TESTS)
  dcm_add_test(NAME synth_test
    SOURCES behaviour_test.cc writer_test.cc
    DEPS dcm::synth nlohmann_json::nlohmann_json absl::strings)
endif()
