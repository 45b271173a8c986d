#include "vigil/rtos/lockstep_scheduler.hpp"

#include <limits>
#include <stdexcept>
#include <utility>

namespace vigil::rtos {

std::size_t LockstepScheduler::add(PeriodicTaskSpec spec, Body body) {
  if (spec.period_ns <= 0) throw std::invalid_argument("task " + spec.name + ": period must be > 0");
  if (!body) throw std::invalid_argument("task " + spec.name + ": no body");
  Task task{std::move(spec), std::move(body), 0, {}};
  task.next_release_ns = clock_->now() + task.spec.phase_ns;
  tasks_.push_back(std::move(task));
  return tasks_.size() - 1;
}

void LockstepScheduler::runUntil(TimeNs until_ns) {
  stop_requested_ = false;
  while (!stop_requested_) {
    // The next release: earliest time, then highest priority, then the
    // task added first. A linear scan: the table has a handful of tasks.
    Task* next = nullptr;
    for (Task& t : tasks_) {
      if (t.next_release_ns > until_ns) continue;
      if (next == nullptr || t.next_release_ns < next->next_release_ns ||
          (t.next_release_ns == next->next_release_ns && t.spec.priority > next->spec.priority))
        next = &t;
    }
    if (next == nullptr) break;
    const TimeNs release = next->next_release_ns;
    if (release > clock_->now()) clock_->set(release);
    next->next_release_ns = release + next->spec.period_ns;
    ++next->stats.releases;
    next->stats.last_release_ns = release;
    next->body(release);
    // A body that pushed the clock past its next release (a test's slow
    // driver) missed those releases: they are counted and skipped, as on the
    // robot, never run as a burst of late calls.
    const TimeNs now = clock_->now();
    if (now > next->next_release_ns) {
      const TimeNs missed = (now - next->next_release_ns - 1) / next->spec.period_ns + 1;
      next->next_release_ns += missed * next->spec.period_ns;
      next->stats.missed_releases += static_cast<std::uint64_t>(missed);
    }
  }
  if (!stop_requested_ && clock_->now() < until_ns) clock_->set(until_ns);
}

}  // namespace vigil::rtos
