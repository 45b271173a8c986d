// Real-time threads and what they measure: histogram percentiles, the stats
// seqlock, memory locking, RtTask's fallback without privilege, periodic
// releases with overrun skipping (deterministically on a ManualClock, loosely
// on the real clock), the triggered task, and no heap per cycle.
//
// Timing on a shared machine drifts: nothing here asserts a tight time. The
// real-clock tests assert counts with wide margins and the properties that
// hold whatever the scheduling (releases on the grid, no catch-up burst).
#include <gtest/gtest.h>
#include <linux/capability.h>
#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "allocation_counter.hpp"
#include "vigil/rtos/clock.hpp"
#include "vigil/rtos/memory_lock.hpp"
#include "vigil/rtos/rt_task.hpp"
#include "vigil/rtos/task_stats.hpp"

namespace {

using vigil::rtos::DurationHistogram;
using vigil::rtos::kNsPerMs;
using vigil::rtos::kNsPerUs;
using vigil::rtos::ManualClock;
using vigil::rtos::MonotonicClock;
using vigil::rtos::PeriodicTask;
using vigil::rtos::PeriodicTaskSpec;
using vigil::rtos::RtTask;
using vigil::rtos::RtTaskConfig;
using vigil::rtos::TaskStats;
using vigil::rtos::TimeNs;
using vigil::rtos::TriggeredTask;

// Waits (really) until `done()` or about `timeout`; true if done.
template <typename Pred>
bool waitFor(Pred done, std::chrono::milliseconds timeout = std::chrono::milliseconds(5000)) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

// ---- DurationHistogram / TaskStats ------------------------------------------

TEST(DurationHistogram, BucketsTileTheRangeAndStayNarrow) {
  EXPECT_EQ(DurationHistogram::bucketOf(-5), 0u);
  EXPECT_EQ(DurationHistogram::bucketOf(0), 0u);
  EXPECT_EQ(DurationHistogram::bucketOf(7), 7u);
  EXPECT_EQ(DurationHistogram::bucketOf(8), 8u);
  for (std::size_t b = 0; b + 1 < DurationHistogram::kBuckets; ++b) {
    const TimeNs lo = DurationHistogram::bucketLowerNs(b);
    const TimeNs hi = DurationHistogram::bucketUpperNs(b);
    ASSERT_LT(lo, hi) << b;
    ASSERT_EQ(DurationHistogram::bucketOf(lo), b);
    ASSERT_EQ(DurationHistogram::bucketOf(hi - 1), b);
    ASSERT_EQ(DurationHistogram::bucketLowerNs(b + 1), hi) << "no gaps";
    if (lo >= 8) {
      ASSERT_LE((hi - lo) * 8, lo) << "at most 12.5 % wide";
    }
  }
  const std::size_t overflow = DurationHistogram::kBuckets - 1;
  EXPECT_EQ(DurationHistogram::bucketOf(TimeNs{1} << 31), overflow);
  EXPECT_EQ(DurationHistogram::bucketOf(3600 * vigil::rtos::kNsPerS), overflow);
  EXPECT_EQ(DurationHistogram::bucketOf((TimeNs{1} << 31) - 1), overflow - 1);
  EXPECT_GE(DurationHistogram::bucketUpperNs(overflow - 1), vigil::rtos::kNsPerS) << "1 us .. 1 s resolved";
}

TEST(DurationHistogram, PercentilesOfKnownInputs) {
  DurationHistogram h;
  EXPECT_EQ(h.quantileNs(0.5), 0);
  EXPECT_EQ(h.maxNs(), 0);
  // 1 us, 2 us, ..., 1000 us in a shuffled order.
  for (TimeNs i = 0; i < 1000; ++i) h.record(((i * 7919) % 1000 + 1) * kNsPerUs);
  EXPECT_EQ(h.count(), 1000u);
  EXPECT_EQ(h.minNs(), 1 * kNsPerUs);
  EXPECT_EQ(h.maxNs(), 1000 * kNsPerUs);
  EXPECT_EQ(h.meanNs(), 500'500);
  // The true p50 is 500 us, p99 990 us: reported as the top of their bucket,
  // never below the true value and less than 12.5 % above it.
  const TimeNs p50 = h.quantileNs(0.5);
  const TimeNs p99 = h.quantileNs(0.99);
  EXPECT_GE(p50, 500 * kNsPerUs);
  EXPECT_LE(p50, 500 * kNsPerUs * 9 / 8);
  EXPECT_GE(p99, 990 * kNsPerUs);
  EXPECT_LE(p99, 1000 * kNsPerUs) << "clamped to the exact maximum";
  EXPECT_EQ(h.quantileNs(1.0), 1000 * kNsPerUs);
  EXPECT_LE(h.quantileNs(0.001), 1 * kNsPerUs * 9 / 8);
}

TEST(DurationHistogram, OneValueIsEveryPercentile) {
  DurationHistogram h;
  h.record(123'456);
  EXPECT_EQ(h.quantileNs(0.01), 123'456);
  EXPECT_EQ(h.quantileNs(0.5), 123'456);
  EXPECT_EQ(h.quantileNs(0.99), 123'456);
}

TEST(DurationHistogram, SkewedTailShowsInP99NotP50) {
  DurationHistogram h;
  for (int i = 0; i < 980; ++i) h.record(10 * kNsPerUs);
  for (int i = 0; i < 20; ++i) h.record(5 * kNsPerMs);
  EXPECT_LE(h.quantileNs(0.5), 10 * kNsPerUs * 9 / 8);
  EXPECT_GE(h.quantileNs(0.99), 5 * kNsPerMs);
  EXPECT_EQ(h.maxNs(), 5 * kNsPerMs);
}

TEST(TaskStats, CountsReleasesMissesAndSkips) {
  TaskStats stats;
  const TimeNs p = 10 * kNsPerMs;
  // release, wake, end, deadline, skipped after
  stats.recordCycle(0, 50 * kNsPerUs, 2 * kNsPerMs, p, 0);
  stats.recordCycle(p, p + 20 * kNsPerUs, p + 3 * kNsPerMs, 2 * p, 0);
  stats.recordCycle(2 * p, 2 * p + 30 * kNsPerUs, 4 * p + 5 * kNsPerMs, 3 * p, 2);  // overran 2.5 periods
  const auto snap = stats.snapshot();
  EXPECT_EQ(snap.releases, 3u);
  EXPECT_EQ(snap.deadline_misses, 1u);
  EXPECT_EQ(snap.skipped_releases, 2u);
  EXPECT_EQ(snap.jitter.count(), 3u);
  EXPECT_EQ(snap.jitter.maxNs(), 50 * kNsPerUs);
  EXPECT_EQ(snap.jitter.minNs(), 20 * kNsPerUs);
  EXPECT_EQ(snap.compute.maxNs(), 2 * p + 5 * kNsPerMs - 30 * kNsPerUs);
  const auto s = snap.summary();
  EXPECT_EQ(s.releases, 3u);
  EXPECT_EQ(s.jitter_max_ns, 50 * kNsPerUs);
  EXPECT_GE(s.jitter_p50_ns, 30 * kNsPerUs);
  EXPECT_LE(s.jitter_p50_ns, 30 * kNsPerUs * 9 / 8);
  EXPECT_EQ(s.compute_max_ns, snap.compute.maxNs());

  const std::string table = vigil::rtos::formatStatsTable({{"control-loop-with-long-name", s}});
  EXPECT_NE(table.find("releases"), std::string::npos);
  EXPECT_NE(table.find("control-loop-wi"), std::string::npos) << "names cut at 15 characters";
  EXPECT_EQ(table.find("control-loop-with"), std::string::npos);
}

TEST(TaskStats, SnapshotIsConsistentWhileTheTaskWrites) {
  // The writer records cycles whose every field derives from one number;
  // the reader checks that what it copies belongs together. Bursts of
  // back-to-back cycles (far denser than any real task) make the reader
  // collide with the writer; the pauses between them let it finish a copy.
  TaskStats stats;
  std::atomic<bool> stop{false};
  std::thread writer([&] {
    for (TimeNs k = 1; !stop.load(std::memory_order_relaxed); ++k) {
      const TimeNs release = k * kNsPerMs;
      stats.recordCycle(release, release + (k % 100) * kNsPerUs, release + kNsPerMs / 2, release + kNsPerMs,
                        static_cast<std::uint64_t>(k % 3 == 0));
      if (k % 64 == 0) std::this_thread::sleep_for(std::chrono::microseconds(20));
    }
  });
  int bad = 0;
  int non_empty = 0;
  for (int i = 0; i < 2000; ++i) {
    const auto s = stats.snapshot();
    std::uint64_t jitter_buckets = 0;
    std::uint64_t compute_buckets = 0;
    for (std::size_t b = 0; b < DurationHistogram::kBuckets; ++b) {
      jitter_buckets += s.jitter.bucketCount(b);
      compute_buckets += s.compute.bucketCount(b);
    }
    if (s.jitter.count() != s.releases || s.compute.count() != s.releases) ++bad;
    if (jitter_buckets != s.releases || compute_buckets != s.releases) ++bad;
    if (s.skipped_releases != s.releases / 3) ++bad;  // k % 3 == 0 for k = 1..releases
    if (s.deadline_misses != 0) ++bad;
    if (s.releases > 0) ++non_empty;
    if ((i & 63) == 0) std::this_thread::yield();
  }
  stop.store(true);
  writer.join();
  EXPECT_EQ(bad, 0);
  EXPECT_GT(non_empty, 0);
}

// ---- memory ---------------------------------------------------------------------

TEST(MemoryLock, LocksOrSaysWhyNot) {
  const auto r = vigil::rtos::lockMemory();
  if (r.locked) {
    EXPECT_EQ(r.error, 0);
    EXPECT_TRUE(r.message.empty());
  } else {
    // Unprivileged: EPERM or ENOMEM (RLIMIT_MEMLOCK), a warning for the log.
    EXPECT_TRUE(r.error == EPERM || r.error == ENOMEM || r.error == EAGAIN) << r.error;
    EXPECT_NE(r.message.find("mlockall"), std::string::npos) << r.message;
  }
  vigil::rtos::unlockMemory();
}

TEST(MemoryLock, PrefaultedStackDoesNotFaultAgain) {
  long again = -1;
  std::thread([&] {
    constexpr std::size_t kBytes = std::size_t{512} * 1024;
    vigil::rtos::prefaultStack(kBytes);
    rusage before{};
    getrusage(RUSAGE_THREAD, &before);
    vigil::rtos::prefaultStack(kBytes);
    rusage after{};
    getrusage(RUSAGE_THREAD, &after);
    again = after.ru_minflt - before.ru_minflt;
  }).join();
  // 128 pages touched twice: the second time they are all there.
  EXPECT_GE(again, 0);
  EXPECT_LE(again, 4);
}

// ---- RtTask ---------------------------------------------------------------------

// Whether this process may create a SCHED_FIFO thread at `priority`
// (CAP_SYS_NICE or RLIMIT_RTPRIO): what RtTask should find out by itself.
bool mayUseFifo(int priority) {
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  sched_param param{};
  param.sched_priority = priority;
  pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
  pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
  pthread_attr_setschedparam(&attr, &param);
  pthread_t t{};
  const int e = pthread_create(
      &t, &attr, [](void*) -> void* { return nullptr; }, nullptr);
  pthread_attr_destroy(&attr);
  if (e == 0) pthread_join(t, nullptr);
  return e == 0;
}

std::optional<int> firstAllowedCpu() {
  cpu_set_t cpus;
  CPU_ZERO(&cpus);
  if (sched_getaffinity(0, sizeof cpus, &cpus) != 0) return std::nullopt;
  for (int c = 0; c < CPU_SETSIZE; ++c)
    if (CPU_ISSET(static_cast<std::size_t>(c), &cpus)) return c;
  return std::nullopt;
}

TEST(RtTask, RunsWithFifoOrFallsBackAndSaysSo) {
  const bool privileged = mayUseFifo(50);
  RtTask task(RtTaskConfig{"vigil-test-task-with-a-long-name", 50, {}});
  std::atomic<bool> ran{false};
  int policy = -1;
  int prio = -1;
  std::array<char, 32> name{};
  const auto& status = task.start([&] {
    sched_param param{};
    pthread_getschedparam(pthread_self(), &policy, &param);
    prio = param.sched_priority;
    pthread_getname_np(pthread_self(), name.data(), name.size());
    ran.store(true);
  });
  task.join();
  EXPECT_TRUE(ran.load()) << "the task runs whatever it was granted";
  EXPECT_STREQ(name.data(), "vigil-test-task") << "15 characters kept";
  EXPECT_EQ(status.fell_back, !privileged);
  if (status.fell_back) {
    GTEST_LOG_(INFO) << "as expected without CAP_SYS_NICE: " << status.message;
    EXPECT_FALSE(status.realtime);
    EXPECT_EQ(status.sched_error, EPERM);
    EXPECT_NE(status.message.find("SCHED_FIFO priority 50 refused"), std::string::npos) << status.message;
    EXPECT_EQ(policy, SCHED_OTHER);
  } else {
    EXPECT_TRUE(status.realtime);
    EXPECT_TRUE(status.message.empty()) << status.message;
    EXPECT_EQ(policy, SCHED_FIFO);
    EXPECT_EQ(prio, 50);
  }
}

TEST(RtTask, EndsAsAnOrdinaryThread) {
  // Thread exit takes locks that spin with sched_yield; a SCHED_FIFO thread
  // spinning there starves the holder (rt_task.cpp). What runs at the
  // thread's exit (a thread_local's destructor) finds it SCHED_OTHER.
  if (!mayUseFifo(50)) GTEST_SKIP() << "SCHED_FIFO not granted here: nothing to give up";
  static std::atomic<int> policy_at_exit{-1};
  struct AtExit {
    ~AtExit() {
      sched_param param{};
      int policy = -1;
      pthread_getschedparam(pthread_self(), &policy, &param);
      policy_at_exit.store(policy);
    }
  };
  RtTask task(RtTaskConfig{"vigil-exit", 50, {}});
  int policy_in_body = -1;
  task.start([&] {
    thread_local AtExit at_exit;
    (void)at_exit;
    sched_param param{};
    pthread_getschedparam(pthread_self(), &policy_in_body, &param);
  });
  task.join();
  EXPECT_EQ(policy_in_body, SCHED_FIFO);
  EXPECT_EQ(policy_at_exit.load(), SCHED_OTHER);
}

// Takes CAP_SYS_NICE out of the calling thread's effective set (capabilities
// are per thread: the rest of the process keeps it); threads it creates
// inherit the reduced set. A no-op for an unprivileged process.
bool dropCapSysNiceInThisThread() {
  __user_cap_header_struct header{_LINUX_CAPABILITY_VERSION_3, 0};
  std::array<__user_cap_data_struct, 2> data{};
  if (syscall(SYS_capget, &header, data.data()) != 0) return false;
  data[0].effective &= ~(1U << CAP_SYS_NICE);
  return syscall(SYS_capset, &header, data.data()) == 0;
}

TEST(RtTask, WithoutCapSysNiceFallsBackToSchedOtherAndStillRuns) {
  // Whatever this machine grants, run the unprivileged case: from a thread
  // without CAP_SYS_NICE (a robot started without it, CI in a container).
  bool dropped = false;
  bool fifo_still_allowed = false;
  vigil::rtos::RtTaskStatus status;
  std::atomic<int> runs{0};
  int policy = -1;
  std::thread([&] {
    dropped = dropCapSysNiceInThisThread();
    fifo_still_allowed = mayUseFifo(80);
    RtTask task(RtTaskConfig{"unprivileged", 80, {}});
    status = task.start([&] {
      sched_param param{};
      pthread_getschedparam(pthread_self(), &policy, &param);
      runs.fetch_add(1);
    });
    task.join();
  }).join();
  ASSERT_TRUE(dropped);
  if (fifo_still_allowed) GTEST_SKIP() << "RLIMIT_RTPRIO >= 80 here: SCHED_FIFO needs no capability";
  EXPECT_EQ(runs.load(), 1) << "never fails to start";
  EXPECT_TRUE(status.fell_back);
  EXPECT_FALSE(status.realtime);
  EXPECT_EQ(status.sched_error, EPERM);
  EXPECT_EQ(policy, SCHED_OTHER);
  EXPECT_NE(status.message.find("task unprivileged: SCHED_FIFO priority 80 refused"), std::string::npos)
      << status.message;
  EXPECT_NE(status.message.find("CAP_SYS_NICE"), std::string::npos) << "says what to grant";
}

TEST(RtTask, PriorityZeroIsAnOrdinaryThreadByChoice) {
  RtTask task(RtTaskConfig{"plain", 0, {}});
  std::atomic<int> runs{0};
  const auto& status = task.start([&] { runs.fetch_add(1); });
  task.join();
  task.join();  // idempotent
  EXPECT_EQ(runs.load(), 1);
  EXPECT_FALSE(status.realtime);
  EXPECT_FALSE(status.fell_back);
  EXPECT_TRUE(status.message.empty());
  EXPECT_THROW(task.start([] {}), std::logic_error);
}

TEST(RtTask, PinsToAnAllowedCpuAndReportsAnImpossibleOne) {
  const auto cpu = firstAllowedCpu();
  ASSERT_TRUE(cpu.has_value());
  {
    RtTask task(RtTaskConfig{"pinned", 0, {*cpu, 0, std::size_t{64} * 1024}});
    int ran_on = -1;
    const auto& status = task.start([&] { ran_on = sched_getcpu(); });
    task.join();
    EXPECT_TRUE(status.pinned) << status.message;
    EXPECT_EQ(ran_on, *cpu);
  }
  {
    RtTask task(RtTaskConfig{"nowhere", 0, {CPU_SETSIZE - 1, 0, 0}});
    std::atomic<bool> ran{false};
    const auto& status = task.start([&] { ran.store(true); });
    task.join();
    EXPECT_TRUE(ran.load()) << "an impossible CPU is reported, not fatal";
    EXPECT_FALSE(status.pinned);
    EXPECT_NE(status.affinity_error, 0);
    EXPECT_NE(status.message.find("pinning to CPU"), std::string::npos) << status.message;
  }
}

TEST(RtTask, RejectsImpossibleConfiguration) {
  EXPECT_THROW(RtTask(RtTaskConfig{"x", 100, {}}), std::invalid_argument);
  EXPECT_THROW(RtTask(RtTaskConfig{"x", -1, {}}), std::invalid_argument);
  EXPECT_THROW(RtTask(RtTaskConfig{"x", 0, {-2, 0, 0}}), std::invalid_argument);
  ManualClock clock;
  EXPECT_THROW(PeriodicTask(PeriodicTaskSpec{"x", 0, 0, 0}, clock, [](TimeNs) {}), std::invalid_argument);
  EXPECT_THROW(PeriodicTask(PeriodicTaskSpec{"x", 0, 10, -1}, clock, [](TimeNs) {}), std::invalid_argument);
  EXPECT_THROW(PeriodicTask(PeriodicTaskSpec{"x", 0, 10, 0}, clock, {}), std::invalid_argument);
}

// ---- PeriodicTask on a ManualClock: the skip rule, exactly -------------------

TEST(PeriodicTask, ManualClockSkipsOverrunReleasesAndResumesOnTheGrid) {
  ManualClock clock(1000);
  constexpr TimeNs kPeriod = 10;
  // Per call: how far the body pushes the clock (its "compute time").
  const std::array<TimeNs, 6> compute = {0, 10, 25, 20, 0, 0};
  std::array<TimeNs, 6> releases{};
  std::array<TimeNs, 6> now_at_start{};
  std::size_t calls = 0;
  PeriodicTask* self = nullptr;
  PeriodicTask task(PeriodicTaskSpec{"manual", 0, kPeriod, 5}, clock, [&](TimeNs release) {
    releases[calls] = release;
    now_at_start[calls] = clock.now();
    clock.advance(compute[calls]);
    if (++calls == compute.size()) self->requestStop();
  });
  self = &task;
  task.start(995);  // epoch 995 + phase 5: releases at 1000, 1010, ...
  task.join();
  ASSERT_EQ(calls, compute.size());
  // 1000: 0; 1010: ends 1020 = its deadline, in time; 1020: ends 1045, so
  // 1030 and 1040 are skipped; 1050: ends 1070, skips 1060, and 1070 is due
  // right away (not missed); then 1080.
  EXPECT_EQ(releases, (std::array<TimeNs, 6>{1000, 1010, 1020, 1050, 1070, 1080}));
  EXPECT_EQ(now_at_start, releases) << "the ManualClock jumps to each release";
  const auto s = task.stats().snapshot();
  EXPECT_EQ(s.releases, 6u);
  EXPECT_EQ(s.deadline_misses, 2u);
  EXPECT_EQ(s.skipped_releases, 3u);
  EXPECT_EQ(s.jitter.maxNs(), 0);
  EXPECT_EQ(s.compute.maxNs(), 25);
  EXPECT_FALSE(task.status().fell_back) << "priority 0 asks for nothing";
}

// ---- PeriodicTask on the real clock: loose counts, exact properties ---------

TEST(PeriodicTask, MonotonicClockReleasesAt200Hz) {
  MonotonicClock clock;
  constexpr TimeNs kPeriod = 5 * kNsPerMs;  // 200 Hz
  std::atomic<std::uint64_t> calls{0};
  std::atomic<bool> off_grid{false};
  TimeNs epoch = 0;
  PeriodicTask task(PeriodicTaskSpec{"hz200", 30, kPeriod, 0}, clock, [&](TimeNs release) {
    if ((release - epoch) % kPeriod != 0) off_grid.store(true);
    calls.fetch_add(1);
  });
  epoch = clock.now();
  const auto& status = task.start(epoch);
  if (status.fell_back) GTEST_LOG_(INFO) << status.message;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  task.requestStop();
  task.join();
  const TimeNs elapsed = clock.now() - epoch;
  const auto expected = static_cast<std::uint64_t>(elapsed / kPeriod) + 1;
  const auto s = task.stats().snapshot();
  EXPECT_EQ(s.releases, calls.load());
  EXPECT_GE(calls.load(), 30u) << "at least half of 300 ms at 200 Hz";
  EXPECT_LE(calls.load(), expected + 2) << "never more releases than the grid has";
  EXPECT_LE(s.releases + s.skipped_releases, expected + 2) << "run or skipped, each grid point once";
  EXPECT_FALSE(off_grid.load());
  EXPECT_GT(s.jitter.maxNs(), 0) << "a real clock wakes after its deadline";
  const auto row = vigil::rtos::formatStatsRow("hz200", s.summary());
  GTEST_LOG_(INFO) << "\n" << vigil::rtos::formatStatsHeader() << "\n" << row;
}

TEST(PeriodicTask, MonotonicClockOverrunIsCountedAndNotCaughtUp) {
  MonotonicClock clock;
  constexpr TimeNs kPeriod = 10 * kNsPerMs;
  constexpr std::size_t kMaxCalls = 64;
  std::array<TimeNs, kMaxCalls> release_at{};
  std::array<TimeNs, kMaxCalls> end_at{};
  std::atomic<std::size_t> calls{0};
  PeriodicTask task(PeriodicTaskSpec{"overrun", 0, kPeriod, 0}, clock, [&](TimeNs release) {
    const std::size_t i = calls.load();
    if (i >= kMaxCalls) return;
    release_at[i] = release;
    if (i == 2) clock.sleepUntil(release + kPeriod * 5 / 2);  // 2.5 periods, once
    end_at[i] = clock.now();
    calls.store(i + 1);
  });
  const TimeNs epoch = clock.now();
  task.start(epoch);
  ASSERT_TRUE(waitFor([&] { return calls.load() >= 6; }));
  task.requestStop();
  task.join();
  const std::size_t n = std::min(calls.load(), kMaxCalls);
  const auto s = task.stats().snapshot();
  EXPECT_GE(s.skipped_releases, 2u) << "the releases at +1 and +2 periods were missed";
  EXPECT_GE(s.deadline_misses, 1u);
  EXPECT_GE(release_at[3], release_at[2] + 3 * kPeriod);
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_EQ((release_at[i] - epoch) % kPeriod, 0) << "release " << i << " on the grid";
    // No burst: every release was still ahead (or due) when the previous
    // body returned, so none ran late merely to catch up.
    if (i + 1 < n) {
      EXPECT_GE(release_at[i + 1], end_at[i]) << "release " << i + 1;
    }
  }
}

// ---- TriggeredTask --------------------------------------------------------------

TEST(TriggeredTask, RunsOncePerNotifyWhenItKeepsUp) {
  MonotonicClock clock;
  std::atomic<int> runs{0};
  TriggeredTask task(RtTaskConfig{"triggered", 20, {}}, clock, [&](TimeNs) { runs.fetch_add(1); });
  task.start();
  for (int i = 1; i <= 20; ++i) {
    task.notify();
    ASSERT_TRUE(waitFor([&] { return runs.load() >= i; })) << i;
  }
  task.requestStop();
  task.join();
  const auto s = task.stats().snapshot();
  EXPECT_EQ(runs.load(), 20);
  EXPECT_EQ(s.releases, 20u);
  EXPECT_EQ(s.skipped_releases, 0u);
  EXPECT_EQ(s.deadline_misses, 0u) << "no deadline given";
}

TEST(TriggeredTask, NotificationsWhileBusyAreCoalesced) {
  ManualClock clock(0);
  std::atomic<int> runs{0};
  std::atomic<bool> inside{false};
  std::atomic<bool> gate{false};
  std::array<TimeNs, 4> notified_at{};
  TriggeredTask task(
      RtTaskConfig{"coalesce", 0, {}}, clock,
      [&](TimeNs notified) {
        const int r = runs.load();
        if (r < 4) notified_at[static_cast<std::size_t>(r)] = notified;
        inside.store(true);
        while (!gate.load()) std::this_thread::yield();
        runs.store(r + 1);
      },
      /*deadline_ns=*/5);
  task.start();
  clock.set(100);
  task.notify();
  ASSERT_TRUE(waitFor([&] { return inside.load(); }));
  for (int i = 0; i < 9; ++i) {
    clock.set(200 + i);
    task.notify();  // the first is pending, the other eight fold into it
  }
  clock.set(300);
  gate.store(true);
  ASSERT_TRUE(waitFor([&] { return runs.load() == 2; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  task.requestStop();
  task.join();
  EXPECT_EQ(runs.load(), 2) << "one run for the first notify, one for the nine while busy";
  EXPECT_EQ(notified_at[0], 100);
  EXPECT_EQ(notified_at[1], 200) << "the body gets the first notification it serves";
  const auto s = task.stats().snapshot();
  EXPECT_EQ(s.releases, 2u);
  EXPECT_EQ(s.skipped_releases, 8u);
  EXPECT_EQ(s.deadline_misses, 2u) << "both ended at 300, later than notify + 5";
}

// ---- no heap per cycle ----------------------------------------------------------

TEST(RtosTasksAllocation, StatsRecordAndSnapshotAllocateNothing) {
  TaskStats stats;
  std::uint64_t allocations = 0;
  std::uint64_t seen = 0;
  {
    vigil::test::AllocationScope scope;
    for (TimeNs k = 0; k < 1000; ++k)
      stats.recordCycle(k * 1000, k * 1000 + k, k * 1000 + 500, k * 1000 + 1000, 0);
    const auto snap = stats.snapshot();
    seen = snap.releases;
    allocations = scope.count();
  }
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(seen, 1000u);
}

TEST(RtosTasksAllocation, PeriodicAndTriggeredCyclesAllocateNothing) {
  // Counted from the task's 3rd cycle to its 203rd: sleepUntil, the body
  // call, the stats record and the skip arithmetic, nothing else running
  // (this thread waits in join()). The triggered task is notified from the
  // periodic body, so notify() and its wake-ups are inside the window too.
  ManualClock clock(0);
  std::optional<vigil::test::AllocationScope> scope;
  std::uint64_t allocations = ~0ULL;
  std::atomic<int> triggered{0};
  TriggeredTask consumer(RtTaskConfig{"consumer", 0, {}}, clock, [&](TimeNs) { triggered.fetch_add(1); });
  consumer.start();
  int calls = 0;
  PeriodicTask* self = nullptr;
  PeriodicTask task(PeriodicTaskSpec{"noheap", 0, 10, 0}, clock, [&](TimeNs) {
    ++calls;
    if (calls == 3) scope.emplace();
    // Notify and give the consumer a moment to run (real time: this
    // machine may have one core), so its cycles fall inside the window.
    const int served = triggered.load();
    consumer.notify();
    for (int i = 0; i < 100 && triggered.load() == served; ++i)
      std::this_thread::sleep_for(std::chrono::microseconds(50));
    if (calls % 7 == 0) clock.advance(25);  // overruns too
    if (calls == 203) {
      allocations = scope->count();
      scope.reset();
      self->requestStop();
    }
  });
  self = &task;
  task.start();
  task.join();
  EXPECT_TRUE(waitFor([&] { return triggered.load() > 0; }));
  consumer.requestStop();
  consumer.join();
  EXPECT_EQ(allocations, 0u);
  EXPECT_GT(task.stats().snapshot().skipped_releases, 0u);
}

}  // namespace
