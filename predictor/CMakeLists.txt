# predictor: trajectory predictors and their evaluation metrics (no LibTorch
# here; the learned model gets its own target in this folder).
add_library(dcm_predictor
  constant_velocity.cc
  kalman.cc
  linear_predictor.cc
  metrics.cc
)
add_library(dcm::predictor ALIAS dcm_predictor)
target_include_directories(dcm_predictor PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_predictor PUBLIC
  dcm::common absl::status absl::statusor absl::span absl::strings Eigen3::Eigen)
dcm_target_warnings(dcm_predictor)

if(DCM_BUILD_TESTS)
  dcm_add_test(NAME predictor_test
    SOURCES constant_velocity_test.cc kalman_test.cc linear_predictor_test.cc metrics_test.cc
    DEPS dcm::predictor)
endif()
