# libFuzzer targets, one per parser of outside input that needs no LibTorch
# (fuzz/README.md). Configured only with -DDCM_FUZZ=ON and clang
# (scripts/fuzz); the top-level CMakeLists then adds only the torch-free
# libraries they use (common, store, maps), compiled like them with
# -fsanitize=fuzzer-no-link,address,undefined. The trainer readers, the CLI's
# input parsers, the /metrics request parser and the image header reader
# come in as their single source files: their libraries link LibTorch or
# gRPC.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "DCM_FUZZ needs clang (scripts/fuzz sets clang++-14)")
endif()

# One static library of the stand-alone parser sources.
add_library(dcm_fuzz_parsers STATIC
  ${PROJECT_SOURCE_DIR}/trainer/readers.cc
  ${PROJECT_SOURCE_DIR}/trainer/scene_spec.cc
  ${PROJECT_SOURCE_DIR}/client/inputs.cc
  ${PROJECT_SOURCE_DIR}/server/metrics_http.cc
  ${PROJECT_SOURCE_DIR}/serving/image_header.cc
)
target_include_directories(dcm_fuzz_parsers PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_fuzz_parsers PUBLIC
  dcm::common dcm::store dcm::maps Eigen3::Eigen nlohmann_json::nlohmann_json
  absl::status absl::statusor absl::strings absl::str_format Threads::Threads)

set(DCM_FUZZERS
  ewap_obsmat_fuzzer sgan_text_fuzzer ucy_vsp_fuzzer homography_fuzzer
  scene_spec_fuzzer polygons_fuzzer manifest_fuzzer tracks_fuzzer
  metrics_request_fuzzer image_header_fuzzer)
foreach(_fuzzer ${DCM_FUZZERS})
  add_executable(${_fuzzer} ${_fuzzer}.cc)
  target_link_libraries(${_fuzzer} PRIVATE dcm_fuzz_parsers)
  target_link_options(${_fuzzer} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${_fuzzer} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endforeach()
add_custom_target(dcm_fuzzers DEPENDS ${DCM_FUZZERS})
