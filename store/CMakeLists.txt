add_library(dcm_store
  fs_util.cc
  manifest.cc
  sha256.cc
  version_files.cc
  store.cc
)
add_library(dcm::store ALIAS dcm_store)
target_include_directories(dcm_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_store
  PUBLIC dcm::common absl::status absl::statusor absl::strings absl::time
         nlohmann_json::nlohmann_json
  PRIVATE absl::str_format OpenSSL::Crypto)
dcm_target_warnings(dcm_store)

if(DCM_BUILD_TESTS)
  dcm_add_test(NAME store_test
    SOURCES sha256_test.cc manifest_test.cc store_test.cc
    DEPS dcm::store Threads::Threads)
endif()
