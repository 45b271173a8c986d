#pragma once
// The injected clock. Nothing in dsp/ or app/ reads a clock itself: on the
// robot this is CLOCK_MONOTONIC; in simulation a lockstep clock that the world
// advances, so a simulated run is deterministic and faster than real time.
#include <atomic>
#include <cstdint>

namespace vigil::rtos {

// Nanoseconds on a monotonic time line; the epoch is the clock's own.
using TimeNs = std::int64_t;

constexpr TimeNs kNsPerUs = 1000;
constexpr TimeNs kNsPerMs = 1000 * kNsPerUs;
constexpr TimeNs kNsPerS = 1000 * kNsPerMs;

class Clock {
 public:
  virtual ~Clock() = default;
  virtual TimeNs now() const = 0;
  // Sleeps until the absolute time `deadline` (no drift accumulates).
  virtual void sleepUntil(TimeNs deadline) = 0;
};

// CLOCK_MONOTONIC with clock_nanosleep(TIMER_ABSTIME).
class MonotonicClock final : public Clock {
 public:
  TimeNs now() const override;
  void sleepUntil(TimeNs deadline) override;
};

// A clock that only moves when told to: tests and lockstep simulation.
// sleepUntil() jumps the time forward instead of waiting.
class ManualClock final : public Clock {
 public:
  explicit ManualClock(TimeNs start = 0) : now_(start) {}
  TimeNs now() const override { return now_.load(std::memory_order_acquire); }
  void sleepUntil(TimeNs deadline) override;
  void advance(TimeNs delta) { now_.fetch_add(delta, std::memory_order_acq_rel); }
  void set(TimeNs t) { now_.store(t, std::memory_order_release); }

 private:
  std::atomic<TimeNs> now_;
};

}  // namespace vigil::rtos
