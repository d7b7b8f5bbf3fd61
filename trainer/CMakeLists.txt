# Embeds the real scenes' description so dcm-train works from any directory.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/scenes/ethucy.json DCM_ETHUCY_JSON)
configure_file(builtin_scenes.cc.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_scenes.cc @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS scenes/ethucy.json)

add_library(dcm_trainer
  ${CMAKE_CURRENT_BINARY_DIR}/builtin_scenes.cc
  commands.cc
  dataset.cc
  evaluate.cc
  readers.cc
  render_data.cc
  scene_spec.cc
  summary.cc
  windows.cc
)
add_library(dcm::trainer ALIAS dcm_trainer)
target_include_directories(dcm_trainer PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_trainer PUBLIC dcm::common dcm::maps dcm::predictor dcm::synth dcm::opencv nlohmann_json::nlohmann_json
  absl::str_format spdlog::spdlog)
dcm_target_warnings(dcm_trainer)

add_executable(dcm-train trainer_main.cc)
target_link_libraries(dcm-train PRIVATE dcm::trainer CLI11::CLI11)

if(DCM_BUILD_TESTS)
  dcm_add_test(NAME trainer_test
    SOURCES readers_test.cc scene_spec_test.cc windows_test.cc
    DEPS dcm::trainer)
endif()
