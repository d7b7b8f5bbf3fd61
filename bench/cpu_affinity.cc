#include "bench/cpu_affinity.h"

#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace dcm::bench {

absl::StatusOr<std::vector<int>> ParseCpuList(const std::string& list) {
  std::vector<int> cpus;
  if (list.empty()) {
    cpu_set_t set;
    CPU_ZERO(&set);
    if (sched_getaffinity(0, sizeof(set), &set) != 0)
      return absl::InternalError(absl::StrCat("sched_getaffinity: ", std::strerror(errno)));
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &set)) cpus.push_back(c);
    return cpus;
  }
  const auto bad = [&list] {
    return absl::InvalidArgumentError(
        absl::StrCat("cpu list '", list, "': expected e.g. 0 or 1,3 or 0-2"));
  };
  for (absl::string_view part : absl::StrSplit(list, ',')) {
    const std::pair<absl::string_view, absl::string_view> range =
        absl::StrSplit(part, absl::MaxSplits('-', 1));
    int first = 0, last = 0;
    if (!absl::SimpleAtoi(range.first, &first)) return bad();
    last = first;
    if (!range.second.empty() && !absl::SimpleAtoi(range.second, &last)) return bad();
    if (first < 0 || last < first || last >= CPU_SETSIZE) return bad();
    for (int c = first; c <= last; ++c) cpus.push_back(c);
  }
  std::sort(cpus.begin(), cpus.end());
  cpus.erase(std::unique(cpus.begin(), cpus.end()), cpus.end());
  return cpus;
}

absl::Status PinProcess(pid_t pid, const std::vector<int>& cpus) {
  if (cpus.empty()) return absl::InvalidArgumentError("PinProcess: no CPUs");
  cpu_set_t set;
  CPU_ZERO(&set);
  for (int c : cpus) CPU_SET(c, &set);
  const std::string tasks = absl::StrCat("/proc/", pid == 0 ? getpid() : pid, "/task");
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(tasks, ec)) {
    int tid = 0;
    if (!absl::SimpleAtoi(entry.path().filename().string(), &tid)) continue;
    // A thread may exit meanwhile (ESRCH): nothing to pin then.
    if (sched_setaffinity(tid, sizeof(set), &set) != 0 && errno != ESRCH) {
      return absl::InternalError(absl::StrCat("sched_setaffinity(", tid,
                                              "): ", std::strerror(errno)));
    }
  }
  if (ec) return absl::InternalError(absl::StrCat(tasks, ": ", ec.message()));
  return absl::OkStatus();
}

}  // namespace dcm::bench
