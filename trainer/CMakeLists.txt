# Embeds the real scenes' description so dcm-train works from any directory.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/scenes/ethucy.json DCM_ETHUCY_JSON)
configure_file(builtin_scenes.cc.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_scenes.cc @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS scenes/ethucy.json)
# And the leave-one-scene-out protocol's recordings (trainer/loo.h).
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/scenes/ethucy_loo.json DCM_ETHUCY_LOO_JSON)
configure_file(loo_builtin.cc.in ${CMAKE_CURRENT_BINARY_DIR}/loo_builtin.cc @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS scenes/ethucy_loo.json)

add_library(dcm_trainer
  ${CMAKE_CURRENT_BINARY_DIR}/builtin_scenes.cc
  commands.cc
  dataset.cc
  distributed.cc
  distributed_sync.cc
  evaluate.cc
  experiment.cc
  ${CMAKE_CURRENT_BINARY_DIR}/loo_builtin.cc
  loo.cc
  loo_summary.cc
  plots.cc
  publish.cc
  readers.cc
  render_data.cc
  scene_spec.cc
  summary.cc
  train.cc
  training_data.cc
  uploaded_map.cc
  windows.cc
)
add_library(dcm::trainer ALIAS dcm_trainer)
target_include_directories(dcm_trainer PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_trainer PUBLIC dcm::common dcm::maps dcm::model dcm::store dcm::synth dcm::opencv nlohmann_json::nlohmann_json
  absl::str_format spdlog::spdlog)
dcm_target_warnings(dcm_trainer)
dcm_torch_sources(dcm_trainer train.cc distributed_sync.cc)

# Data-parallel training: c10d's ProcessGroupGloo and TCPStore live in
# libtorch_cpu (Torch's targets already define USE_C10D_GLOO); their headers
# need Gloo's (libgloo-dev). Only distributed_sync.cc includes them.
find_package(Gloo REQUIRED)
target_link_libraries(dcm_trainer PRIVATE gloo dcm::serving)

# The commit recorded in checkpoint manifests, found at every build
# (cmake/SourceCommit.cmake): a configure-time value went stale with each
# new commit built incrementally.
set(DCM_SOURCE_COMMIT_CC ${CMAKE_CURRENT_BINARY_DIR}/source_commit.cc)
add_custom_target(dcm_source_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${DCM_SOURCE_COMMIT_CC}
          -P ${PROJECT_SOURCE_DIR}/cmake/SourceCommit.cmake
  BYPRODUCTS ${DCM_SOURCE_COMMIT_CC}
  COMMENT "Recording the source commit"
  VERBATIM)
target_sources(dcm_trainer PRIVATE ${DCM_SOURCE_COMMIT_CC})
add_dependencies(dcm_trainer dcm_source_commit)

add_executable(dcm-train trainer_main.cc)
target_link_libraries(dcm-train PRIVATE dcm::trainer CLI11::CLI11)

if(DCM_BUILD_TESTS)
  # Links LibTorch through dcm::trainer; its suites take about a second each.
  dcm_add_test(NAME trainer_test ONE_PROCESS
    SOURCES distributed_test.cc loo_test.cc plots_test.cc publish_test.cc readers_test.cc
            scene_spec_test.cc windows_test.cc
    DEPS dcm::trainer)
  # The LibTorch training tests, in one executable, one process per suite
  # (each torch process costs ~0.7 s to start; the suites take 2-50 s).
  dcm_add_test(NAME trainer_model_test PER_SUITE
    SOURCES train_test.cc maps_benefit_test.cc uploaded_map_test.cc
    DEPS dcm::trainer dcm::serving dcm::store)
  dcm_torch_sources(trainer_model_test uploaded_map_test.cc)
endif()
