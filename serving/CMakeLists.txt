# serving: the server's core without gRPC (docs/serving.md): store watcher,
# loaders, ModelManager, the LibTorch engine (engine.cc is the only file
# that includes torch) and the map-free fallback.
add_library(dcm_serving
  engine.cc
  fallback.cc
  loader.cc
  model_manager.cc
  scene_upload.cc
  store_source.cc
)
add_library(dcm::serving ALIAS dcm_serving)
# The upload's PNG/JPEG header reader: no OpenCV, no LibTorch (also fuzzed).
add_library(dcm_image_header image_header.cc)
target_include_directories(dcm_image_header PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_image_header PUBLIC absl::status absl::statusor absl::strings)
dcm_target_warnings(dcm_image_header)
target_include_directories(dcm_serving PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_serving
  PUBLIC dcm::common dcm::model dcm::store absl::status absl::statusor absl::span
         absl::time absl::synchronization nlohmann_json::nlohmann_json
  PRIVATE dcm_image_header dcm::maps dcm::opencv absl::strings absl::cord spdlog::spdlog Threads::Threads)
dcm_target_warnings(dcm_serving)
dcm_torch_sources(dcm_serving engine.cc)

if(DCM_BUILD_TESTS)
  # No LibTorch: OpenCV only encodes the test images.
  dcm_add_test(NAME image_header_test
    SOURCES image_header_test.cc
    DEPS dcm_image_header dcm::opencv)
  # Every serving test links LibTorch: one executable, one process (each
  # torch process costs ~0.7 s to start). dcm::trainer publishes the test checkpoints.
  dcm_add_test(NAME serving_test ONE_PROCESS
    SOURCES engine_test.cc fallback_test.cc model_manager_test.cc
    DEPS dcm::serving dcm::trainer dcm::maps dcm::opencv)
  dcm_torch_sources(serving_test engine_test.cc model_manager_test.cc)
endif()
