cmake_minimum_required(VERSION 3.25)
project(dcm VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
endif()
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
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

# Every binary lands in build/bin/.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(DcmDependencies)
include(DcmHelpers)

if(DCM_BUILD_TESTS)
  enable_testing()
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
