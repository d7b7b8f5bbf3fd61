# libFuzzer targets, one per parser of outside input (fuzz/README.md), in
# three builds:
# * DCM_FUZZ=ON with clang (scripts/fuzz): only the torch-free parser
#   targets and the libraries they use (common, store, maps), compiled with
#   -fsanitize=fuzzer-no-link,address,undefined. The trainer readers, the
#   CLI's input parsers, the /metrics request parser and the image header
#   reader come in as their single source files: their libraries link
#   LibTorch or gRPC.
# * DCM_FUZZ_TORCH=ON in the sanitized clang build (scripts/test --asan):
#   the targets that need LibTorch or a whole server, linked against that
#   build's libraries.
# * The normal build with tests: every target linked with replay_main.cc
#   instead of libFuzzer, and a ctest test per target that replays its seed
#   corpus and runs a few seconds of blind mutations (the CI hook).
# zlib's crc32 for archive_fuzzer (zip_crc.h).
find_package(ZLIB REQUIRED)

set(DCM_PARSER_FUZZERS
  ewap_obsmat_fuzzer sgan_text_fuzzer ucy_vsp_fuzzer homography_fuzzer
  scene_spec_fuzzer polygons_fuzzer manifest_fuzzer tracks_fuzzer
  metrics_request_fuzzer image_header_fuzzer)
set(DCM_TORCH_FUZZERS archive_fuzzer predict_request_fuzzer upload_stream_fuzzer)

# One static library of the stand-alone parser sources.
function(dcm_fuzz_parsers_library)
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
endfunction()

# The targets that need LibTorch or the server; SUFFIX names the binaries.
function(dcm_torch_fuzz_targets suffix)
  add_library(dcm_fuzz_server STATIC fuzz_server.cc)
  target_include_directories(dcm_fuzz_server PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(dcm_fuzz_server PUBLIC dcm::server dcm::proto PRIVATE dcm::bench)
  add_executable(archive_fuzzer${suffix} archive_fuzzer.cc ${ARGN})
  target_include_directories(archive_fuzzer${suffix} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(archive_fuzzer${suffix} PRIVATE dcm::model ${TORCH_LIBRARIES} ZLIB::ZLIB)
  dcm_torch_sources(archive_fuzzer${suffix} archive_fuzzer.cc)
  add_executable(predict_request_fuzzer${suffix} predict_request_fuzzer.cc ${ARGN})
  target_link_libraries(predict_request_fuzzer${suffix} PRIVATE dcm_fuzz_server)
  add_executable(upload_stream_fuzzer${suffix} upload_stream_fuzzer.cc ${ARGN})
  target_link_libraries(upload_stream_fuzzer${suffix} PRIVATE dcm_fuzz_server dcm::store dcm::opencv)
endfunction()

if(NOT DCM_FUZZ AND NOT DCM_FUZZ_TORCH)
  dcm_fuzz_parsers_library()
  # Compiled once for the 13 replay binaries.
  add_library(dcm_fuzz_replay_main OBJECT replay_main.cc)
  dcm_torch_fuzz_targets(_replay $<TARGET_OBJECTS:dcm_fuzz_replay_main>)
  foreach(_fuzzer ${DCM_PARSER_FUZZERS})
    add_executable(${_fuzzer}_replay ${_fuzzer}.cc $<TARGET_OBJECTS:dcm_fuzz_replay_main>)
    target_link_libraries(${_fuzzer}_replay PRIVATE dcm_fuzz_parsers)
  endforeach()
  foreach(_fuzzer ${DCM_PARSER_FUZZERS} ${DCM_TORCH_FUZZERS})
    set_target_properties(${_fuzzer}_replay PROPERTIES
      RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
    add_test(NAME fuzz.${_fuzzer}
      COMMAND ${_fuzzer}_replay --mutate-seconds 1 ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${_fuzzer}
      WORKING_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
    set_tests_properties(fuzz.${_fuzzer} PROPERTIES TIMEOUT 120 LABELS fuzz)
  endforeach()
  return()
endif()

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "DCM_FUZZ and DCM_FUZZ_TORCH need clang (scripts/fuzz, scripts/test --asan)")
endif()

if(DCM_FUZZ_TORCH)
  dcm_torch_fuzz_targets("")
  foreach(_fuzzer ${DCM_TORCH_FUZZERS})
    target_link_options(${_fuzzer} PRIVATE -fsanitize=fuzzer)
    set_target_properties(${_fuzzer} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  endforeach()
  add_custom_target(dcm_torch_fuzzers DEPENDS ${DCM_TORCH_FUZZERS})
  return()
endif()

dcm_fuzz_parsers_library()

foreach(_fuzzer ${DCM_PARSER_FUZZERS})
  add_executable(${_fuzzer} ${_fuzzer}.cc)
  target_link_libraries(${_fuzzer} PRIVATE dcm_fuzz_parsers)
  target_link_options(${_fuzzer} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${_fuzzer} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endforeach()
add_custom_target(dcm_fuzzers DEPENDS ${DCM_PARSER_FUZZERS})
