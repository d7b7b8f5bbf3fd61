// CPU placement for the benchmarks: pin a process (every one of its
// threads, and so the threads it starts later) to a CPU list, so the
// server and the load generator can run on disjoint cores.
#ifndef DCM_BENCH_CPU_AFFINITY_H_
#define DCM_BENCH_CPU_AFFINITY_H_

#include <sys/types.h>

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dcm::bench {

// "0", "1,3", "0-2" -> CPU numbers, sorted and unique. "" = every CPU this
// process may use now. INVALID_ARGUMENT naming the list otherwise.
absl::StatusOr<std::vector<int>> ParseCpuList(const std::string& list);

// Sets the affinity of every thread of `pid` (0 = this process) to `cpus`.
// INVALID_ARGUMENT for an empty list, INTERNAL with errno text otherwise.
absl::Status PinProcess(pid_t pid, const std::vector<int>& cpus);

}  // namespace dcm::bench

#endif  // DCM_BENCH_CPU_AFFINITY_H_
