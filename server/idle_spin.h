// IdleSpinners: one thread per CPU of this process that spins at the
// lowest scheduling priority (SCHED_IDLE), so the CPU never halts and never
// switches to another process while the server waits for its next request.
//
// Why: on the virtual machines measured here (docs/serving.md,
// "Latency") waking a process whose CPU halted or ran another
// process costs 150-300 us per wake-up, and a request wakes the server at
// least once; a thread of the same process keeps the CPU in the server's
// address space, and any real work preempts it at once. The price is a
// whole CPU per spinner, always: for a server pinned to dedicated cores
// (dcm-server --idle-spin), never for a shared machine.
#ifndef DCM_SERVER_IDLE_SPIN_H_
#define DCM_SERVER_IDLE_SPIN_H_

#include <atomic>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"

namespace dcm::server {

class IdleSpinners {
 public:
  // One spinner per CPU in this process' affinity mask (sched_getaffinity),
  // each pinned to its CPU. INTERNAL when SCHED_IDLE cannot be set.
  static absl::StatusOr<std::unique_ptr<IdleSpinners>> Start();
  ~IdleSpinners();  // stops and joins
  IdleSpinners(const IdleSpinners&) = delete;
  IdleSpinners& operator=(const IdleSpinners&) = delete;

  int count() const { return static_cast<int>(threads_.size()); }

 private:
  IdleSpinners() = default;
  std::atomic<bool> stop_{false};
  std::vector<std::thread> threads_;
};

}  // namespace dcm::server

#endif  // DCM_SERVER_IDLE_SPIN_H_
