cmake_minimum_required(VERSION 3.25)
project(dcm VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
endif()
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

# RelWithDebInfo with line tables only (-g1, after CMake's -g): full -g made
# the torch sources ~40% slower to compile (sgan.cc: 55 s user vs 32 s) and
# their objects 4x larger, for variable locations nobody reads in an
# optimised build; stack traces and profiles keep file and line.
option(DCM_LINE_TABLES_ONLY "RelWithDebInfo: -g1 instead of full -g" ON)
if(DCM_LINE_TABLES_ONLY)
  add_compile_options($<$<CONFIG:RelWithDebInfo>:-g1>)
endif()

# Unity builds: each target's sources are compiled in batches of up to 8,
# one translation unit per batch, so the gRPC, Protobuf, Abseil, OpenCV and
# GoogleTest headers nearly every source includes are parsed once per batch
# rather than once per source (README, "Measured figures": build). An
# edit recompiles its whole batch: -DDCM_UNITY_BUILD=OFF compiles each
# source on its own. Names at namespace scope of a .cc file must therefore
# be unique within its target.
option(DCM_UNITY_BUILD "Compile each target's sources in batches (unity build)" ON)
set(CMAKE_UNITY_BUILD ${DCM_UNITY_BUILD})
if(DCM_UNITY_BUILD AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC takes a batch's included .cc files for headers and warns about their
  # classes holding members of file-local types (the Impl idiom).
  add_compile_options(-Wno-subobject-linkage)
endif()

option(DCM_BUILD_TESTS "Build the unit and end-to-end tests" ON)
# libFuzzer targets of the input parsers (fuzz/, scripts/fuzz): clang only,
# and then nothing else is built. The normal build leaves it OFF.
option(DCM_FUZZ "Build only the libFuzzer targets (clang)" OFF)
if(DCM_FUZZ)
  set(DCM_BUILD_TESTS OFF CACHE BOOL "" FORCE)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined
                      -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Sanitized builds of everything, tests included (scripts/test --asan,
# --tsan; each in its own build directory): DCM_SANITIZE is the value of
# -fsanitize, e.g. address,undefined or thread. Recovery from UBSan reports
# is off, so a report fails its test. With clang, DCM_FUZZ_TORCH=ON also
# instruments for libFuzzer and adds the targets that need LibTorch and the
# server (fuzz/CMakeLists.txt), linked against the libraries of this build.
set(DCM_SANITIZE "" CACHE STRING "-fsanitize value for every target (empty: none)")
option(DCM_FUZZ_TORCH "With DCM_SANITIZE and clang: also the LibTorch/server fuzz targets" OFF)
if(DCM_SANITIZE)
  add_compile_options(-fsanitize=${DCM_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${DCM_SANITIZE})
  if(DCM_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  if(DCM_FUZZ_TORCH)
    if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
      message(FATAL_ERROR "DCM_FUZZ_TORCH needs clang (scripts/test --asan sets clang++-14)")
    endif()
    add_compile_options(-fsanitize=fuzzer-no-link)
  endif()
endif()

# Binaries record only the shared libraries they use (as Ubuntu's toolchain
# does by default): a test of the readers then does not load LibTorch, whose
# start costs ~0.5 s per process, and ctest starts one process per test case.
add_link_options(LINKER:--as-needed)

# Every binary lands in build/bin/.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(DcmDependencies)
include(DcmHelpers)

if(NOT DCM_FUZZ AND DCM_TORCH_PCH)
  add_library(dcm_torch_pch STATIC cmake/torch_pch.cc)
  target_link_libraries(dcm_torch_pch PRIVATE ${TORCH_LIBRARIES})
  # Some torch targets compile with -pthread (gRPC's), and GCC rejects a
  # header precompiled with other macros (_REENTRANT): all of them get it.
  target_compile_options(dcm_torch_pch PRIVATE -pthread)
  target_precompile_headers(dcm_torch_pch PRIVATE <torch/torch.h>)
endif()

if(DCM_BUILD_TESTS)
  enable_testing()
  add_library(dcm_gtest_main STATIC tests/testing/gtest_main.cc)
  target_link_libraries(dcm_gtest_main PUBLIC GTest::gtest PRIVATE dcm::common)
endif()

# The real ETH/UCY data root used by the data tests; absent -> those tests skip.
set(DCM_ETHUCY_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data/ethucy"
    CACHE PATH "Root of the real ETH/UCY data (tests skip when absent)")

if(DCM_FUZZ)
  add_subdirectory(common)
  add_subdirectory(store)
  add_subdirectory(maps)
  add_subdirectory(fuzz)
  return()
endif()

add_subdirectory(common)
add_subdirectory(store)
add_subdirectory(maps)
add_subdirectory(predictor)
add_subdirectory(trainer)
add_subdirectory(synth)
add_subdirectory(proto)
add_subdirectory(serving)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(bench)
if(DCM_BUILD_TESTS)
  add_subdirectory(tests)
endif()
# The fuzz targets: their replay tests (normal build) or, with
# DCM_FUZZ_TORCH, the libFuzzer binaries of the LibTorch/server targets.
if(DCM_FUZZ_TORCH OR DCM_BUILD_TESTS)
  add_subdirectory(fuzz)
endif()
