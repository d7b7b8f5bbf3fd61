add_library(dcm_common
  allocator.cc
  file.cc
  homography.cc
  rng.cc
  shard.cc
)
add_library(dcm::common ALIAS dcm_common)
target_include_directories(dcm_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_common PUBLIC absl::status absl::statusor absl::strings Eigen3::Eigen)
dcm_target_warnings(dcm_common)

if(DCM_BUILD_TESTS)
  dcm_add_test(NAME common_test
    SOURCES file_test.cc homography_test.cc rng_test.cc shard_test.cc
    DEPS dcm::common)
endif()
