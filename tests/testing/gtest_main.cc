// main() of every dcm test executable (instead of GTest::gtest_main): runs
// the selected tests, then tells ctest two things GoogleTest's exit code does
// not. ctest runs some executables one process per test suite
// (dcm_add_test(... PER_SUITE)), and there a filter that selects nothing, or
// a suite whose every test skipped (the real-data tests without the data),
// would otherwise pass:
//   - no test selected: exit 1, so a stale or mistyped filter fails;
//   - every selected test skipped, none failed: exit 77, which ctest reports
//     as skipped (SKIP_RETURN_CODE, cmake/DcmHelpers.cmake).
// It allocates as the binaries do (common/allocator.h): the tests that train
// models would otherwise fault their tensors' pages in on every step (an Ours
// training epoch in MapsBenefitTest took 2.5x as long).
#include <cstdio>

#include "common/allocator.h"
#include "gtest/gtest.h"

namespace {

constexpr int kSkippedExitCode = 77;

}  // namespace

int main(int argc, char** argv) {
  dcm::TuneAllocatorForTensors();
  testing::InitGoogleTest(&argc, argv);
  const int rc = RUN_ALL_TESTS();
  const testing::UnitTest& unit = *testing::UnitTest::GetInstance();
  if (rc != 0) return rc;
  if (unit.test_to_run_count() == 0 && !testing::GTEST_FLAG(list_tests)) {
    std::fprintf(stderr, "no test matched the filter \"%s\"\n",
                 testing::GTEST_FLAG(filter).c_str());
    return 1;
  }
  if (unit.test_to_run_count() > 0 &&
      unit.skipped_test_count() == unit.test_to_run_count()) {
    return kSkippedExitCode;
  }
  return 0;
}
