#include "server/idle_spin.h"

#include <pthread.h>
#include <sched.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"

namespace dcm::server {

absl::StatusOr<std::unique_ptr<IdleSpinners>> IdleSpinners::Start() {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof(allowed), &allowed) != 0)
    return absl::InternalError(absl::StrCat("sched_getaffinity: ", std::strerror(errno)));
  std::unique_ptr<IdleSpinners> spinners(new IdleSpinners());
  for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu) {
    if (!CPU_ISSET(cpu, &allowed)) continue;
    absl::Notification ready;
    int error = 0;
    spinners->threads_.emplace_back([&, cpu, s = spinners.get()] {
      cpu_set_t one;
      CPU_ZERO(&one);
      CPU_SET(cpu, &one);
      sched_param param{};
      param.sched_priority = 0;
      int failed = pthread_setaffinity_np(pthread_self(), sizeof(one), &one);
      if (failed == 0)
        failed = pthread_setschedparam(pthread_self(), SCHED_IDLE, &param);
      error = failed;  // read by Start only after ready
      ready.Notify();
      if (failed != 0) return;
      while (!s->stop_.load(std::memory_order_relaxed)) {
#if defined(__x86_64__) || defined(__i386__)
        __builtin_ia32_pause();
#endif
      }
    });
    ready.WaitForNotification();
    if (error != 0) {
      return absl::InternalError(
          absl::StrCat("idle spinner on CPU ", cpu, ": ", std::strerror(error)));
    }
  }
  return spinners;
}

IdleSpinners::~IdleSpinners() {
  stop_.store(true);
  for (std::thread& t : threads_) t.join();
}

}  // namespace dcm::server
