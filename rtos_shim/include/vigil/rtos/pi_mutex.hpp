#pragma once
// A mutex with priority inheritance, for the few places where real-time
// tasks of different priorities must share state under a lock: while a
// low-priority task holds it, it runs at the priority of the highest task
// waiting for it, so a medium-priority task cannot preempt it and stall the
// high one indefinitely (priority inversion). std::mutex gives no such
// guarantee (glibc's default protocol is PTHREAD_PRIO_NONE).
//
// BasicLockable + try_lock (Lockable), so std::lock_guard, std::unique_lock
// and std::scoped_lock work. Prefer the lock-free SpscQueue / LatestBuffer
// between tasks; this is for what they cannot express.
#include <pthread.h>

namespace vigil::rtos {

class PiMutex {
 public:
  // If the platform refuses PTHREAD_PRIO_INHERIT (no PI futexes), the mutex
  // is an ordinary one and priorityInheritance() says so; it never throws
  // for that. Throws std::system_error only if no mutex can be made at all.
  PiMutex();
  ~PiMutex();
  PiMutex(const PiMutex&) = delete;
  PiMutex& operator=(const PiMutex&) = delete;

  // A failing lock/unlock is a programming error (EDEADLK: already held by
  // this thread; EPERM: not the owner) and aborts: there is no sane way for
  // a control loop to continue past it.
  void lock();
  bool try_lock();  // NOLINT(readability-identifier-naming): the Lockable name
  void unlock();

  bool priorityInheritance() const { return priority_inheritance_; }
  pthread_mutex_t* native_handle() { return &mutex_; }  // NOLINT(readability-identifier-naming)

 private:
  pthread_mutex_t mutex_{};
  bool priority_inheritance_ = false;
};

}  // namespace vigil::rtos
