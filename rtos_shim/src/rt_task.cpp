#include "vigil/rtos/rt_task.hpp"

#include <sched.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <system_error>
#include <utility>

#include "vigil/rtos/memory_lock.hpp"

namespace vigil::rtos {

namespace {

constexpr std::size_t kMaxThreadName = 15;  // the kernel's TASK_COMM_LEN - 1

void semWait(sem_t& sem) {
  while (sem_wait(&sem) != 0 && errno == EINTR) {
  }
}

// pthread_create with SCHED_FIFO at `priority` (explicit, not inherited) or,
// for priority 0, the default attributes. Returns pthread_create's error.
int createThread(pthread_t& thread, void* (*entry)(void*), void* arg, int priority, std::size_t stack_bytes) {
  pthread_attr_t attr;
  if (const int e = pthread_attr_init(&attr); e != 0) return e;
  int e = 0;
  if (stack_bytes > 0) e = pthread_attr_setstacksize(&attr, stack_bytes);
  if (e == 0 && priority > 0) {
    sched_param param{};
    param.sched_priority = priority;
    e = pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
    if (e == 0) e = pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
    if (e == 0) e = pthread_attr_setschedparam(&attr, &param);
  }
  if (e == 0) e = pthread_create(&thread, &attr, entry, arg);
  pthread_attr_destroy(&attr);
  return e;
}

}  // namespace

// ---- RtTask -----------------------------------------------------------------

RtTask::RtTask(RtTaskConfig config) : config_(std::move(config)) {
  if (config_.priority < 0 || config_.priority > 99)
    throw std::invalid_argument("task " + config_.name +
                                ": priority must be 0 (SCHED_OTHER) or 1..99 (SCHED_FIFO)");
  if (config_.placement.cpu < -1 || config_.placement.cpu >= CPU_SETSIZE)
    throw std::invalid_argument("task " + config_.name + ": cpu must be -1 (any) or a CPU index");
  if (config_.name.size() > kMaxThreadName) config_.name.resize(kMaxThreadName);
  if (sem_init(&go_, 0, 0) != 0) throw std::system_error(errno, std::generic_category(), "sem_init");
}

RtTask::~RtTask() {
  requestStop();
  join();
  sem_destroy(&go_);
}

const RtTaskStatus& RtTask::start(std::function<void()> run) {
  if (started_) throw std::logic_error("task " + config_.name + ": started twice");
  if (!run) throw std::invalid_argument("task " + config_.name + ": nothing to run");
  run_ = std::move(run);
  const int priority = config_.priority;
  const std::size_t stack = config_.placement.stack_bytes;

  int e = createThread(thread_, &RtTask::entry, this, priority, stack);
  if (e != 0 && priority > 0) {
    // EPERM: no CAP_SYS_NICE and RLIMIT_RTPRIO below the priority. The
    // thread runs anyway, as an ordinary one.
    status_.sched_error = e;
    status_.fell_back = true;
    e = createThread(thread_, &RtTask::entry, this, 0, stack);
  }
  if (e != 0)
    throw std::system_error(e, std::generic_category(), "task " + config_.name + ": pthread_create");
  started_ = true;
  status_.realtime = priority > 0 && !status_.fell_back;

  // The thread waits on go_ until this is done, so its body never runs
  // unnamed or on the wrong CPU.
  pthread_setname_np(thread_, config_.name.c_str());
  if (config_.placement.cpu >= 0) {
    cpu_set_t cpus;
    CPU_ZERO(&cpus);
    CPU_SET(static_cast<std::size_t>(config_.placement.cpu), &cpus);
    status_.affinity_error = pthread_setaffinity_np(thread_, sizeof cpus, &cpus);
    status_.pinned = status_.affinity_error == 0;
  }

  if (status_.fell_back) {
    status_.message = "task " + config_.name + ": SCHED_FIFO priority " + std::to_string(priority) +
                      " refused (" + std::strerror(status_.sched_error) +
                      "), running as SCHED_OTHER; grant CAP_SYS_NICE or raise RLIMIT_RTPRIO (LimitRTPRIO=)";
  }
  if (config_.placement.cpu >= 0 && !status_.pinned) {
    if (!status_.message.empty()) status_.message += "; ";
    status_.message += "task " + config_.name + ": pinning to CPU " + std::to_string(config_.placement.cpu) +
                       " refused (" + std::strerror(status_.affinity_error) + "), running on any CPU";
  }
  sem_post(&go_);
  return status_;
}

void RtTask::join() {
  if (!started_ || joined_) return;
  pthread_join(thread_, nullptr);
  joined_ = true;
}

void* RtTask::entry(void* self) {
  auto* task = static_cast<RtTask*>(self);
  semWait(task->go_);
  prefaultStack(task->config_.placement.prefault_stack_bytes);
  task->run_();
  // The body is done: end as an ordinary thread. Thread exit takes locks
  // that spin with sched_yield (the allocator's, AddressSanitizer's
  // quarantine); with every task leaving at once as SCHED_FIFO, the spinners
  // starved the holder on 2 cores and `vigil run` never stopped after
  // SIGTERM (test_runtime SigtermStopsInOrder, dev build as root: 10 min
  // at 188 % CPU in __asan::AsanThread::Destroy).
  const sched_param ordinary{};
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &ordinary);
  return nullptr;
}

// ---- PeriodicTask -----------------------------------------------------------

namespace {

RtTaskConfig threadConfig(const PeriodicTaskSpec& spec, const ThreadPlacement& placement) {
  if (spec.period_ns <= 0) throw std::invalid_argument("task " + spec.name + ": period must be > 0");
  if (spec.phase_ns < 0) throw std::invalid_argument("task " + spec.name + ": phase must be >= 0");
  return RtTaskConfig{spec.name, spec.priority, placement};
}

}  // namespace

PeriodicTask::PeriodicTask(PeriodicTaskSpec spec, Clock& clock, Body body, ThreadPlacement placement)
    : spec_(std::move(spec)),
      clock_(&clock),
      body_(std::move(body)),
      thread_(threadConfig(spec_, placement)) {
  if (!body_) throw std::invalid_argument("task " + spec_.name + ": no body");
}

PeriodicTask::~PeriodicTask() {
  requestStop();
  join();
}

const RtTaskStatus& PeriodicTask::start() {
  return start(clock_->now());
}

const RtTaskStatus& PeriodicTask::start(TimeNs epoch_ns) {
  const TimeNs first = epoch_ns + spec_.phase_ns;
  return thread_.start([this, first] { loop(first); });
}

void PeriodicTask::loop(TimeNs first_release_ns) {
  const TimeNs period = spec_.period_ns;
  TimeNs release = first_release_ns;
  while (!thread_.stopRequested()) {
    clock_->sleepUntil(release);
    if (thread_.stopRequested()) break;
    const TimeNs wake = clock_->now();
    body_(release);
    const TimeNs end = clock_->now();
    const TimeNs deadline = release + period;
    // The next release is the first of the grid not already past; the ones
    // the body ran over are skipped, not run in a burst.
    // A release exactly at `end` is due now, not missed.
    TimeNs next = deadline;
    std::uint64_t skipped = 0;
    if (next < end) {
      const TimeNs behind = (end - next + period - 1) / period;
      skipped = static_cast<std::uint64_t>(behind);
      next += behind * period;
    }
    stats_.recordCycle(release, wake, end, deadline, skipped);
    release = next;
  }
}

// ---- TriggeredTask ----------------------------------------------------------

TriggeredTask::TriggeredTask(RtTaskConfig config, Clock& clock, Body body, TimeNs deadline_ns)
    : clock_(&clock), body_(std::move(body)), deadline_ns_(deadline_ns), thread_(std::move(config)) {
  if (!body_) throw std::invalid_argument("task " + thread_.config().name + ": no body");
  if (deadline_ns_ < 0)
    throw std::invalid_argument("task " + thread_.config().name + ": deadline must be >= 0");
  if (sem_init(&wake_, 0, 0) != 0) throw std::system_error(errno, std::generic_category(), "sem_init");
}

TriggeredTask::~TriggeredTask() {
  requestStop();
  join();
  sem_destroy(&wake_);
}

const RtTaskStatus& TriggeredTask::start() {
  return thread_.start([this] { loop(); });
}

void TriggeredTask::notify() {
  TimeNs expected = kNothingPending;
  if (pending_since_.compare_exchange_strong(expected, clock_->now(), std::memory_order_acq_rel)) {
    sem_post(&wake_);
  } else {
    coalesced_.fetch_add(1, std::memory_order_relaxed);
  }
}

void TriggeredTask::requestStop() {
  thread_.requestStop();
  sem_post(&wake_);  // wakes the task if it is waiting
}

void TriggeredTask::loop() {
  for (;;) {
    semWait(wake_);
    if (thread_.stopRequested()) break;
    // One post per successful compare-exchange in notify(), so this is the
    // notification that posted (kNothingPending only after a stop's post).
    const TimeNs notified = pending_since_.exchange(kNothingPending, std::memory_order_acq_rel);
    if (notified == kNothingPending) continue;
    const TimeNs wake = clock_->now();
    body_(notified);
    const TimeNs end = clock_->now();
    const TimeNs deadline = deadline_ns_ > 0 ? notified + deadline_ns_ : std::numeric_limits<TimeNs>::max();
    stats_.recordCycle(notified, wake, end, deadline, coalesced_.exchange(0, std::memory_order_relaxed));
  }
}

}  // namespace vigil::rtos
