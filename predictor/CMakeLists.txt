# predictor: trajectory predictors and their evaluation metrics (dcm_predictor,
# no LibTorch), and the Deep Context Maps model (dcm_model, LibTorch;
# docs/model.md). LibTorch's CMake config links it --no-as-needed, so a binary
# linking dcm_model loads it (~0.5 s per process start) even when it calls
# none of it: the baselines' and metrics' users link dcm_predictor alone.
add_library(dcm_predictor
  torch_archive.cc
  torch_pickle.cc
  constant_velocity.cc
  kalman.cc
  linear_predictor.cc
  generator_kernel.cc
  lstm_kernel.cc
  metrics.cc
  sample_metrics.cc
  sample_selection.cc
  model_config.cc
)
add_library(dcm::predictor ALIAS dcm_predictor)
# The kernels' helpers pass vectors by value between inlined functions:
# GCC's -Wpsabi note about the AVX calling convention concerns calls that
# never happen (it fires where the clones are emitted, so the files are
# compiled on their own, not in a unity batch).
set_source_files_properties(lstm_kernel.cc generator_kernel.cc PROPERTIES
  SKIP_UNITY_BUILD_INCLUSION ON COMPILE_OPTIONS -Wno-psabi)
target_include_directories(dcm_predictor PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_predictor PUBLIC
  dcm::common absl::status absl::statusor absl::span absl::strings absl::str_format Eigen3::Eigen
  nlohmann_json::nlohmann_json)
target_link_libraries(dcm_predictor PRIVATE PkgConfig::LIBZIP)
dcm_target_warnings(dcm_predictor)

# The torch code is kept in these few files (each costs ~20 s to compile even
# with the precompiled <torch/torch.h>).
add_library(dcm_model
  context_maps.cc
  sgan.cc
  generator_inference.cc
  map_auxiliary.cc
  losses.cc
  deep_context_model.cc
)
add_library(dcm::model ALIAS dcm_model)
target_link_libraries(dcm_model PUBLIC dcm::predictor ${TORCH_LIBRARIES})
dcm_target_warnings(dcm_model)
dcm_torch_sources(dcm_model
  context_maps.cc sgan.cc generator_inference.cc map_auxiliary.cc losses.cc deep_context_model.cc)

if(DCM_BUILD_TESTS)
  dcm_add_test(NAME predictor_test
    SOURCES torch_archive_test.cc constant_velocity_test.cc kalman_test.cc linear_predictor_test.cc
            lstm_kernel_test.cc metrics_test.cc sample_metrics_test.cc sample_selection_test.cc
    DEPS dcm::predictor PkgConfig::LIBZIP)
  # All LibTorch tests in one executable, run as one process (each torch
  # process costs ~0.7 s to start).
  dcm_add_test(NAME predictor_model_test ONE_PROCESS
    SOURCES model_config_test.cc model_test.cc model_training_test.cc
    DEPS dcm::model PkgConfig::LIBZIP)
  dcm_torch_sources(predictor_model_test model_test.cc model_training_test.cc)
endif()
