#include "vigil/rtos/clock.hpp"

#include <cerrno>
#include <ctime>

namespace vigil::rtos {

TimeNs MonotonicClock::now() const {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<TimeNs>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

void MonotonicClock::sleepUntil(TimeNs deadline) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(deadline / kNsPerS);
  ts.tv_nsec = static_cast<long>(deadline % kNsPerS);
  // Absolute deadline: a signal interrupting the sleep just resumes it.
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

void ManualClock::sleepUntil(TimeNs deadline) {
  TimeNs current = now_.load(std::memory_order_acquire);
  while (current < deadline && !now_.compare_exchange_weak(current, deadline, std::memory_order_acq_rel)) {
  }
}

}  // namespace vigil::rtos
