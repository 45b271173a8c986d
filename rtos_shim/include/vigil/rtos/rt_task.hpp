#pragma once
// The firmware's threads. RtTask is a named thread with a SCHED_FIFO
// priority and an optional CPU; PeriodicTask runs a body on absolute
// release times of the injected Clock; TriggeredTask runs a body when
// another thread calls notify() (the anomaly task, woken per new frame).
//
// Never fail to start for want of privilege: without CAP_SYS_NICE (or an
// RLIMIT_RTPRIO at least the priority) the kernel refuses SCHED_FIFO, and the
// thread then runs as an ordinary SCHED_OTHER thread. That is reported once,
// in the status start() returns (a flag and one line for the caller's log;
// rtos_shim knows no logger), so a developer laptop, CI and an unconfigured
// robot run the same firmware, only with worse latency.
//
// Allocation happens at construction and start() only (the std::function,
// the thread's stack, the status message); a running task's machinery does
// not allocate, so a body that does not allocate keeps the cycle heap-free.
//
// Periodic releases are absolute: release k is at epoch + phase + k*period,
// slept to with clock.sleepUntil() (clock_nanosleep(TIMER_ABSTIME) on
// MonotonicClock), so lateness never accumulates. A body that overruns
// skips the releases it missed (counted in the stats) and the task resumes
// at the first release still in the future: a burst of catch-up cycles on
// stale data would only make the next cycle late too.
#include <pthread.h>
#include <semaphore.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>

#include "vigil/rtos/clock.hpp"
#include "vigil/rtos/task_spec.hpp"
#include "vigil/rtos/task_stats.hpp"

namespace vigil::rtos {

// Where and how a task's thread runs, beyond its name and priority.
struct ThreadPlacement {
  int cpu = -1;                          // pin to this CPU index; -1: any CPU
  std::size_t stack_bytes = 0;           // 0: the system default (8 MiB on glibc)
  std::size_t prefault_stack_bytes = 0;  // touched before the first cycle (see prefaultStack)
};

struct RtTaskConfig {
  std::string name;  // the thread's name (ps, top, perf): at most 15 characters are kept
  int priority = 0;  // SCHED_FIFO 1..99; 0: SCHED_OTHER on purpose
  ThreadPlacement placement;
};

// What start() got; the same for the task's whole life.
struct RtTaskStatus {
  bool realtime = false;   // runs SCHED_FIFO at the requested priority
  bool fell_back = false;  // asked for SCHED_FIFO and got SCHED_OTHER
  bool pinned = false;     // runs on placement.cpu only
  int sched_error = 0;     // errno of the SCHED_FIFO attempt (EPERM: no CAP_SYS_NICE / RLIMIT_RTPRIO)
  int affinity_error = 0;  // errno of the CPU pinning (EINVAL: no such CPU, or not allowed)
  std::string message;     // one line for the caller's log when something was refused; empty otherwise
};

class RtTask {
 public:
  // Throws std::invalid_argument on a priority outside 0..99 or a cpu < -1.
  explicit RtTask(RtTaskConfig config);
  ~RtTask();  // requestStop() and join()
  RtTask(const RtTask&) = delete;
  RtTask& operator=(const RtTask&) = delete;

  // Creates the thread, applies name, priority and CPU, then lets it run
  // `run`. Falls back as described above; throws std::system_error only if
  // no thread can be created at all, std::logic_error if already started.
  const RtTaskStatus& start(std::function<void()> run);

  // Any thread. `run` is expected to poll stopRequested() and return.
  void requestStop() { stop_requested_.store(true, std::memory_order_release); }
  bool stopRequested() const { return stop_requested_.load(std::memory_order_acquire); }
  // Waits for `run` to return. Idempotent; not from the task's own thread.
  void join();
  bool running() const { return started_ && !joined_; }

  const RtTaskStatus& status() const { return status_; }
  const RtTaskConfig& config() const { return config_; }

 private:
  static void* entry(void* self);

  RtTaskConfig config_;
  RtTaskStatus status_;
  std::function<void()> run_;
  pthread_t thread_{};
  sem_t go_{};  // the thread waits here until its name and CPU are applied
  std::atomic<bool> stop_requested_{false};
  bool started_ = false;
  bool joined_ = false;
};

// A task released every spec.period_ns on `clock`. The body gets its planned
// release time and runs on the task's thread; it must not block on anything
// a lower-priority task holds, and should not allocate.
class PeriodicTask {
 public:
  using Body = std::function<void(TimeNs release_ns)>;

  // Throws std::invalid_argument on a non-positive period, a negative phase,
  // an empty body or a bad priority/cpu. `clock` must outlive the task.
  PeriodicTask(PeriodicTaskSpec spec, Clock& clock, Body body, ThreadPlacement placement = {});
  ~PeriodicTask();  // requestStop() and join()
  PeriodicTask(const PeriodicTask&) = delete;
  PeriodicTask& operator=(const PeriodicTask&) = delete;

  // Releases at epoch + phase + k * period (k = 0, 1, ...). Several tasks
  // started with the same epoch share one time grid. start() = start(now).
  const RtTaskStatus& start();
  const RtTaskStatus& start(TimeNs epoch_ns);

  // Any thread, the body included. The task finishes the cycle it is in, or
  // its current sleep (at most one period), and returns.
  void requestStop() { thread_.requestStop(); }
  void join() { thread_.join(); }

  const PeriodicTaskSpec& spec() const { return spec_; }
  const RtTaskStatus& status() const { return thread_.status(); }
  const TaskStats& stats() const { return stats_; }

 private:
  void loop(TimeNs first_release_ns);

  PeriodicTaskSpec spec_;
  Clock* clock_;
  Body body_;
  TaskStats stats_;
  RtTask thread_;  // last: joined before the members its thread uses go
};

// A task woken by notify() from another thread: "a new frame is there, take
// the latest". Notifications that arrive while one is still pending are
// coalesced into it (counted as skipped releases); the body is not run once
// per notify. The body gets the time of the notification that woke it;
// jitter in its stats is the wake-up latency (wake - that notification).
//
// notify() never blocks and does not allocate (an atomic compare-exchange
// and, when nothing was pending, sem_post), so a real-time producer may call
// it; sem_post is also async-signal-safe.
class TriggeredTask {
 public:
  using Body = std::function<void(TimeNs notified_ns)>;

  // deadline_ns: a body that ends later than this after its notification
  // counts as a deadline miss; 0: no deadline.
  TriggeredTask(RtTaskConfig config, Clock& clock, Body body, TimeNs deadline_ns = 0);
  ~TriggeredTask();  // requestStop() and join()
  TriggeredTask(const TriggeredTask&) = delete;
  TriggeredTask& operator=(const TriggeredTask&) = delete;

  const RtTaskStatus& start();
  void notify();
  void requestStop();
  void join() { thread_.join(); }

  const RtTaskStatus& status() const { return thread_.status(); }
  const TaskStats& stats() const { return stats_; }

 private:
  static constexpr TimeNs kNothingPending = std::numeric_limits<TimeNs>::min();
  void loop();

  Clock* clock_;
  Body body_;
  TimeNs deadline_ns_;
  TaskStats stats_;
  sem_t wake_{};
  std::atomic<TimeNs> pending_since_{kNothingPending};  // the first un-served notify
  std::atomic<std::uint64_t> coalesced_{0};             // notifies folded into a pending one
  RtTask thread_;                                       // last: see PeriodicTask
};

}  // namespace vigil::rtos
