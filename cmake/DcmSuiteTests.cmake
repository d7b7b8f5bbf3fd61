# Run after a PER_SUITE test executable is built (dcm_add_test in
# DcmHelpers.cmake): lists its tests and writes one ctest test per suite,
# `<suite>` running `<exe> --gtest_filter=<suite>.*`. A suite whose tests are
# all DISABLED_ becomes a disabled ctest test, as gtest_discover_tests does.
#
# Inputs (-D): TEST_EXECUTABLE, CTEST_FILE, WORKING_DIR, TIMEOUT.
execute_process(COMMAND "${TEST_EXECUTABLE}" --gtest_list_tests
                WORKING_DIRECTORY "${WORKING_DIR}"
                OUTPUT_VARIABLE listing RESULT_VARIABLE rc TIMEOUT 60)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${TEST_EXECUTABLE} --gtest_list_tests failed (${rc}):\n${listing}")
endif()
string(REPLACE "\n" ";" lines "${listing}")
set(suites)
foreach(line IN LISTS lines)
  if(line MATCHES "^([^ #][^ ]*)\\.")
    set(suite "${CMAKE_MATCH_1}")
    list(APPEND suites "${suite}")
    set(enabled_${suite} OFF)
  elseif(line MATCHES "^  ([^ ]+)" AND DEFINED suite)
    if(NOT CMAKE_MATCH_1 MATCHES "^DISABLED_" AND NOT suite MATCHES "^DISABLED_")
      set(enabled_${suite} ON)
    endif()
  endif()
endforeach()
set(out "")
foreach(suite IN LISTS suites)
  string(APPEND out
    "add_test([=[${suite}]=] [==[${TEST_EXECUTABLE}]==] [=[--gtest_filter=${suite}.*]=])\n"
    "set_tests_properties([=[${suite}]=] PROPERTIES WORKING_DIRECTORY [==[${WORKING_DIR}]==]"
    " SKIP_RETURN_CODE 77 TIMEOUT ${TIMEOUT}")
  if(NOT enabled_${suite})
    string(APPEND out " DISABLED TRUE")
  endif()
  string(APPEND out ")\n")
endforeach()
file(WRITE "${CTEST_FILE}" "${out}")
