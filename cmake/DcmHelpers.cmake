# dcm_add_test(NAME name SOURCES ... DEPS ...)
# One GoogleTest executable registered with ctest (tests discovered per case).
function(dcm_add_test)
  cmake_parse_arguments(T "" "NAME" "SOURCES;DEPS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE ${T_DEPS} GTest::gtest GTest::gtest_main)
  set_target_properties(${T_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  # Paths for tests/testing/paths.h (environment variables override them).
  target_compile_definitions(${T_NAME} PRIVATE
    DCM_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    DCM_TEST_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
    DCM_TEST_ETHUCY_ROOT="${DCM_ETHUCY_ROOT}")
  target_include_directories(${T_NAME} PRIVATE ${PROJECT_SOURCE_DIR})
  include(GoogleTest)
  gtest_discover_tests(${T_NAME} WORKING_DIRECTORY ${CMAKE_BINARY_DIR} DISCOVERY_TIMEOUT 60)
endfunction()

# Common warning flags for project targets.
function(dcm_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wno-sign-compare)
endfunction()
