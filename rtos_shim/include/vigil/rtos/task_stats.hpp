#pragma once
// What a real-time task did, measured in the task and readable from any
// other thread while it runs (the status page, the log line at shutdown):
// how late it woke (release jitter: actual wake - planned release), how long
// its body took (compute time), how often it ran, how often it finished
// after its next release (deadline miss) and how many releases it therefore
// skipped.
//
// No heap after construction, nothing unbounded in the task's path: times
// go into fixed log-linear histograms (8 linear sub-buckets per power of two
// nanoseconds, as HDR histograms do: every bucket is at most 12.5 % wide, from
// 1 ns to 2^31 ns ~ 2.1 s, above which one overflow bucket), so a percentile
// costs nothing to record and is exact to the bucket; the maximum is exact.
//
// Consistency across threads: a seqlock whose data are themselves atomics.
// The task (the only writer) makes the sequence odd, updates the fields with
// release stores and makes it even again; a reader copies every field with
// acquire loads and retries if the sequence was odd or moved. The writer
// never waits (it is the real-time side); the reader retries only while a
// cycle's few stores are in flight. Atomic fields rather than a plain struct
// copied under the seqlock, because the plain copy is a data race in the C++
// memory model (and ThreadSanitizer says so); and release/acquire on the
// fields rather than fences, which ThreadSanitizer does not model. On x86 a
// relaxed, release or acquire access is the same plain move; on arm64 the
// writer's dozen stores per cycle become stlr.
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "vigil/rtos/clock.hpp"

namespace vigil::rtos {

// A plain (single-thread) histogram of non-negative durations in ns; also
// the snapshot form of the atomic one inside TaskStats.
class DurationHistogram {
 public:
  static constexpr int kSubBucketBits = 3;
  static constexpr std::size_t kSubBuckets = std::size_t{1} << kSubBucketBits;
  static constexpr int kMaxBits = 31;  // values >= 2^31 ns share the overflow bucket
  static constexpr std::size_t kBuckets =
      kSubBuckets + static_cast<std::size_t>(kMaxBits - kSubBucketBits) * kSubBuckets + 1;

  static std::size_t bucketOf(TimeNs value_ns);
  // The values bucket i holds: [lower, upper).
  static TimeNs bucketLowerNs(std::size_t bucket);
  static TimeNs bucketUpperNs(std::size_t bucket);

  void record(TimeNs value_ns);  // negatives count as 0

  std::uint64_t count() const { return count_; }
  TimeNs minNs() const { return count_ == 0 ? 0 : min_ns_; }
  TimeNs maxNs() const { return max_ns_; }
  TimeNs meanNs() const;
  // The q-quantile (0 < q <= 1; 0.5 = median, 0.99 = p99): the largest value
  // of the bucket that holds it, clamped to the exact maximum, so it
  // over-estimates by less than one bucket (12.5 %) and never exceeds max.
  // 0 when empty.
  TimeNs quantileNs(double q) const;
  std::uint64_t bucketCount(std::size_t bucket) const { return counts_[bucket]; }

 private:
  friend class TaskStats;
  std::array<std::uint64_t, kBuckets> counts_{};
  std::uint64_t count_ = 0;
  TimeNs min_ns_ = 0;
  TimeNs max_ns_ = 0;
  TimeNs sum_ns_ = 0;  // 2^63 ns is 292 years of compute
};

// The numbers for a log line, a table row or a JSON object.
struct TaskStatsSummary {
  std::uint64_t releases = 0;          // bodies run
  std::uint64_t deadline_misses = 0;   // bodies that ended after the next release
  std::uint64_t skipped_releases = 0;  // releases not run because a body overran
  TimeNs jitter_p50_ns = 0;
  TimeNs jitter_p99_ns = 0;
  TimeNs jitter_max_ns = 0;
  TimeNs compute_p50_ns = 0;
  TimeNs compute_p99_ns = 0;
  TimeNs compute_max_ns = 0;
};

struct TaskStatsSnapshot {
  std::uint64_t releases = 0;
  std::uint64_t deadline_misses = 0;
  std::uint64_t skipped_releases = 0;
  DurationHistogram jitter;   // wake - planned release
  DurationHistogram compute;  // end of body - wake

  TaskStatsSummary summary() const;
};

class TaskStats {
 public:
  TaskStats() = default;
  TaskStats(const TaskStats&) = delete;
  TaskStats& operator=(const TaskStats&) = delete;

  // The task's own thread (one writer), once per body run: its planned
  // release, when it actually woke, when the body returned, its deadline
  // (the next release) and how many releases are being skipped after it.
  // Wait-free, no allocation.
  void recordCycle(TimeNs release_ns, TimeNs wake_ns, TimeNs end_ns, TimeNs deadline_ns,
                   std::uint64_t skipped_after) noexcept;

  // Any thread: a consistent copy (all fields from the same cycle). Read
  // from a thread of lower priority than the task (a status page, the
  // logger): a higher-priority SCHED_FIFO reader sharing the task's CPU
  // would spin on a writer it had preempted mid-cycle.
  TaskStatsSnapshot snapshot() const;

 private:
  struct AtomicHistogram {
    std::array<std::atomic<std::uint64_t>, DurationHistogram::kBuckets> counts{};
    std::atomic<std::uint64_t> count{0};
    std::atomic<TimeNs> min_ns{0};
    std::atomic<TimeNs> max_ns{0};
    std::atomic<TimeNs> sum_ns{0};
    void record(TimeNs value_ns) noexcept;
    void copyTo(DurationHistogram& out) const;
  };
  std::atomic<std::uint64_t> sequence_{0};
  std::atomic<std::uint64_t> releases_{0};
  std::atomic<std::uint64_t> deadline_misses_{0};
  std::atomic<std::uint64_t> skipped_releases_{0};
  AtomicHistogram jitter_;
  AtomicHistogram compute_;
};

// Text for humans, outside the real-time path (these allocate): one header
// and one row per task, times in microseconds, columns aligned.
std::string formatStatsHeader();
std::string formatStatsRow(std::string_view task_name, const TaskStatsSummary& summary);
std::string formatStatsTable(const std::vector<std::pair<std::string, TaskStatsSummary>>& tasks);

}  // namespace vigil::rtos
