#pragma once
// Deterministic single-thread scheduler for lockstep simulation: the tasks of
// the firmware's task table run at their release times on a ManualClock, in
// time order and, at equal times, in priority order (highest first; ties in
// the order they were added). The clock jumps from release to release, so a
// simulated patrol runs as fast as the computation allows and is the same on
// every run. On the robot the same task bodies run on real-time threads
// (the runtime issue); they never know which.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "vigil/rtos/clock.hpp"
#include "vigil/rtos/task_spec.hpp"

namespace vigil::rtos {

struct LockstepTaskStats {
  std::uint64_t releases = 0;
  TimeNs last_release_ns = 0;
  std::uint64_t missed_releases = 0;  // skipped because a body ran past them
};

class LockstepScheduler {
 public:
  // The body gets its release time (== clock.now() while it runs).
  using Body = std::function<void(TimeNs release_ns)>;

  explicit LockstepScheduler(ManualClock& clock) : clock_(&clock) {}

  // Start-up only. Returns the task's index. Throws std::invalid_argument on
  // a non-positive period or an empty body.
  std::size_t add(PeriodicTaskSpec spec, Body body);

  // Runs every release due at or before `until_ns` (absolute), advancing the
  // clock to each; leaves the clock at until_ns. Stops early after a body
  // calls requestStop() (the clock then stays at that release).
  void runUntil(TimeNs until_ns);
  void requestStop() { stop_requested_ = true; }
  bool stopRequested() const { return stop_requested_; }

  std::size_t taskCount() const { return tasks_.size(); }
  const PeriodicTaskSpec& spec(std::size_t task) const { return tasks_[task].spec; }
  const LockstepTaskStats& stats(std::size_t task) const { return tasks_[task].stats; }

 private:
  struct Task {
    PeriodicTaskSpec spec;
    Body body;
    TimeNs next_release_ns = 0;
    LockstepTaskStats stats;
  };
  ManualClock* clock_;
  std::vector<Task> tasks_;
  bool stop_requested_ = false;
};

}  // namespace vigil::rtos
