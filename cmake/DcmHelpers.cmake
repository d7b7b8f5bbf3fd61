# dcm_add_test(NAME name SOURCES ... DEPS ... [PER_SUITE | ONE_PROCESS])
# One GoogleTest executable registered with ctest: one ctest test per test
# case; with PER_SUITE one per test suite; with ONE_PROCESS one test, `name`,
# running every case in a single process. PER_SUITE and ONE_PROCESS are for
# executables linking LibTorch, whose every process start costs ~0.7 s of
# CPU (its 286 shared libraries): one process per case spent ~2 minutes of
# the suite's CPU on starting torch. ONE_PROCESS is for executables whose
# suites each take about as long as that start (15 suites of
# predictor_model_test took 16 s as 15 processes, 4 s as one); PER_SUITE
# for those with suites of tens of seconds that ctest -j2 should spread.
# main() is tests/testing/gtest_main.cc (fails a filter that selects nothing,
# reports a suite whose every test skipped as skipped).
function(dcm_add_test)
  cmake_parse_arguments(T "PER_SUITE;ONE_PROCESS" "NAME" "SOURCES;DEPS" ${ARGN})
  set(tsan_sources)
  if(DCM_SANITIZE MATCHES "thread")
    # Abseil's Mutex made visible to TSan (tests/testing/tsan_absl.cc).
    set(tsan_sources ${PROJECT_SOURCE_DIR}/tests/testing/tsan_absl.cc)
  endif()
  add_executable(${T_NAME} ${T_SOURCES} ${tsan_sources})
  target_link_libraries(${T_NAME} PRIVATE ${T_DEPS} GTest::gtest dcm_gtest_main ${CMAKE_DL_LIBS})
  set_target_properties(${T_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  # The test code itself at -O1 (what it tests, the libraries, stays at -O2;
  # GCC keeps floating-point semantics at either level).
  target_compile_options(${T_NAME} PRIVATE $<$<CONFIG:RelWithDebInfo>:-O1>)
  # Paths for tests/testing/paths.h (environment variables override them).
  target_compile_definitions(${T_NAME} PRIVATE
    DCM_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    DCM_TEST_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
    DCM_TEST_ETHUCY_ROOT="${DCM_ETHUCY_ROOT}")
  target_include_directories(${T_NAME} PRIVATE ${PROJECT_SOURCE_DIR})
  if(T_ONE_PROCESS)
    add_test(NAME ${T_NAME} COMMAND ${T_NAME} WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(${T_NAME} PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 1500)
  elseif(T_PER_SUITE)
    set(ctest_file "${CMAKE_CURRENT_BINARY_DIR}/${T_NAME}_suites.cmake")
    add_custom_command(TARGET ${T_NAME} POST_BUILD
      COMMAND ${CMAKE_COMMAND} -DTEST_EXECUTABLE=$<TARGET_FILE:${T_NAME}>
              -DCTEST_FILE=${ctest_file} -DWORKING_DIR=${CMAKE_BINARY_DIR} -DTIMEOUT=1500
              -P ${PROJECT_SOURCE_DIR}/cmake/DcmSuiteTests.cmake
      BYPRODUCTS ${ctest_file}
      VERBATIM)
    set(include_file "${CMAKE_CURRENT_BINARY_DIR}/${T_NAME}_include.cmake")
    file(WRITE "${include_file}"
      "if(EXISTS [==[${ctest_file}]==])\n"
      "  include([==[${ctest_file}]==])\n"
      "else()\n"
      "  add_test(${T_NAME}_NOT_BUILT ${T_NAME}_NOT_BUILT)\n"
      "endif()\n")
    set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${include_file}")
  else()
    include(GoogleTest)
    gtest_discover_tests(${T_NAME} WORKING_DIRECTORY ${CMAKE_BINARY_DIR} DISCOVERY_TIMEOUT 60
                         PROPERTIES SKIP_RETURN_CODE 77)
  endif()
endfunction()

# Common warning flags for project targets.
function(dcm_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wno-sign-compare)
endfunction()

# LibTorch's <torch/torch.h> costs ~12 s of every translation unit that
# includes it, so it is compiled once, as a precompiled header owned by
# dcm_torch_pch (top-level CMakeLists.txt), and reused by every target with
# torch sources:
#
#   dcm_torch_sources(target a.cc b.cc)
#
# compiles target's a.cc and b.cc with that header; its other sources,
# including ones added later in the same directory, skip it (they do not
# include torch, and loading a 0.5 GB header costs them time). GCC rejects a
# precompiled header built with other macros, so every such target compiles
# with -pthread like the header, and -Winvalid-pch is an error: a mismatch
# fails the build instead of silently parsing the header again.
# DCM_TORCH_PCH=OFF turns it off (each such source then parses the header).
option(DCM_TORCH_PCH "Precompile <torch/torch.h> once for the torch sources" ON)
function(dcm_torch_sources target)
  if(NOT DCM_TORCH_PCH)
    return()
  endif()
  target_precompile_headers(${target} REUSE_FROM dcm_torch_pch)
  target_compile_options(${target} PRIVATE -pthread -Werror=invalid-pch)
  set(torch_paths)
  foreach(s ${ARGN})
    get_filename_component(p ${s} ABSOLUTE)
    list(APPEND torch_paths ${p})
  endforeach()
  # Run when the directory is done, so sources added after this call count.
  cmake_language(EVAL CODE "
    cmake_language(DEFER CALL _dcm_torch_sources_only [[${target}]] [[${torch_paths}]])")
endfunction()

function(_dcm_torch_sources_only target torch_paths)
  get_target_property(all ${target} SOURCES)
  get_target_property(unity ${target} UNITY_BUILD)
  get_target_property(batch ${target} UNITY_BUILD_BATCH_SIZE)
  if(NOT batch)
    set(batch 8)
  endif()
  if(unity)
    # CMake gives a unity batch the precompiled header whatever its sources
    # say, so the torch sources batch among themselves and the others in
    # groups of their own (UNITY_GROUP), whose generated sources are told to
    # skip the header. Those names are CMake's (3.25: Unity/unity_<group>_cxx.cxx
    # in the target's directory); were they to change, the plain batches
    # would only compile slower, with the header.
    set_property(TARGET ${target} PROPERTY UNITY_BUILD_MODE GROUP)
    get_target_property(binary_dir ${target} BINARY_DIR)
    set(unity_dir ${binary_dir}/CMakeFiles/${target}.dir/Unity)
  endif()
  set(seen)
  set(plain 0)
  foreach(s ${all})
    get_filename_component(p ${s} ABSOLUTE)
    if(p IN_LIST torch_paths)
      list(APPEND seen ${p})
      list(LENGTH seen n)
      math(EXPR group "(${n} - 1) / ${batch}")
      set_source_files_properties(${s} TARGET_DIRECTORY ${target}
                                  PROPERTIES UNITY_GROUP torch${group})
    else()
      math(EXPR group "${plain} / ${batch}")
      math(EXPR plain "${plain} + 1")
      set_source_files_properties(${s} TARGET_DIRECTORY ${target}
                                  PROPERTIES SKIP_PRECOMPILE_HEADERS ON UNITY_GROUP plain${group})
      if(unity)
        set_source_files_properties(${unity_dir}/unity_plain${group}_cxx.cxx
          TARGET_DIRECTORY ${target} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
      endif()
    endif()
  endforeach()
  foreach(p ${torch_paths})
    if(NOT p IN_LIST seen)
      message(FATAL_ERROR "dcm_torch_sources(${target}): ${p} is not one of its sources")
    endif()
  endforeach()
endfunction()
