// Linked into every test executable of a ThreadSanitizer build
// (scripts/test --tsan; cmake/DcmHelpers.cmake): tells TSan about Abseil's
// synchronisation. Debian's libabsl is compiled without TSan, so its Mutex
// (futex based, not pthread) and Notification are invisible to it, and
// every access our code makes under an absl::Mutex would be reported as a
// race. These definitions interpose the exported functions our code calls
// (the dynamic linker binds the library's and our own calls to them), call
// the real ones (dlsym RTLD_NEXT) and add the happens-before edges a lock
// implies: acquire after Lock / Await returns, release before Unlock / Await
// gives the lock up, release on Notify, acquire when WaitForNotification
// returns. Abseil evaluates the Conditions of waiters (our code, reading
// state the mutex guards) inside Await and inside other threads' Unlock,
// while it holds the lock but after the release edge: accesses there are
// ignored (__tsan_ignore_thread_begin/end). Lock-order (deadlock) detection
// is not modelled for these mutexes. Hand-written because no packaged Abseil is built for TSan.
#include <dlfcn.h>

#include <cstdio>
#include <cstdlib>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"

extern "C" void __tsan_acquire(void* addr);
extern "C" void __tsan_release(void* addr);
extern "C" void __tsan_ignore_thread_begin();
extern "C" void __tsan_ignore_thread_end();

namespace {

template <typename Fn>
Fn Real(const char* mangled) {
  void* f = ::dlsym(RTLD_NEXT, mangled);
  if (f == nullptr) {
    std::fprintf(stderr, "tsan_absl: %s not found\n", mangled);
    std::abort();
  }
  return reinterpret_cast<Fn>(f);
}

}  // namespace

namespace absl {
ABSL_NAMESPACE_BEGIN

void Mutex::Lock() {
  static const auto real = Real<void (*)(Mutex*)>("_ZN4absl7debian35Mutex4LockEv");
  real(this);
  __tsan_acquire(this);
}

void Mutex::Unlock() {
  static const auto real = Real<void (*)(Mutex*)>("_ZN4absl7debian35Mutex6UnlockEv");
  __tsan_release(this);
  __tsan_ignore_thread_begin();
  real(this);
  __tsan_ignore_thread_end();
}

void Mutex::Await(const Condition& cond) {
  static const auto real =
      Real<void (*)(Mutex*, const Condition&)>("_ZN4absl7debian35Mutex5AwaitERKNS0_9ConditionE");
  __tsan_release(this);
  __tsan_ignore_thread_begin();
  real(this, cond);
  __tsan_ignore_thread_end();
  __tsan_acquire(this);
}

bool Mutex::AwaitWithDeadline(const Condition& cond, absl::Time deadline) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, absl::Time)>(
      "_ZN4absl7debian35Mutex17AwaitWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  __tsan_release(this);
  __tsan_ignore_thread_begin();
  const bool met = real(this, cond, deadline);
  __tsan_ignore_thread_end();
  __tsan_acquire(this);
  return met;
}

void Notification::Notify() {
  static const auto real =
      Real<void (*)(Notification*)>("_ZN4absl7debian312Notification6NotifyEv");
  __tsan_release(this);
  real(this);
}

void Notification::WaitForNotification() const {
  static const auto real = Real<void (*)(const Notification*)>(
      "_ZNK4absl7debian312Notification19WaitForNotificationEv");
  real(this);
  __tsan_acquire(const_cast<Notification*>(this));
}

ABSL_NAMESPACE_END
}  // namespace absl
