# predictor: trajectory predictors and their evaluation metrics, and the
# Deep Context Maps model (LibTorch; docs/model.md). The torch code is kept in
# a few .cc files (each costs ~15 s and ~1.4 GB to compile).
add_library(dcm_predictor
  constant_velocity.cc
  kalman.cc
  linear_predictor.cc
  metrics.cc
  sample_metrics.cc
  model_config.cc
  context_maps.cc
  sgan.cc
  map_auxiliary.cc
  losses.cc
  deep_context_model.cc
)
add_library(dcm::predictor ALIAS dcm_predictor)
target_include_directories(dcm_predictor PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_predictor PUBLIC
  dcm::common absl::status absl::statusor absl::span absl::strings absl::str_format Eigen3::Eigen
  nlohmann_json::nlohmann_json ${TORCH_LIBRARIES})
dcm_target_warnings(dcm_predictor)

if(DCM_BUILD_TESTS)
  dcm_add_test(NAME predictor_test
    SOURCES constant_velocity_test.cc kalman_test.cc linear_predictor_test.cc metrics_test.cc
            sample_metrics_test.cc
    DEPS dcm::predictor)
  # All LibTorch tests in one executable (each torch process costs ~0.5 s).
  dcm_add_test(NAME predictor_model_test
    SOURCES model_config_test.cc model_test.cc model_training_test.cc
    DEPS dcm::predictor)
endif()
