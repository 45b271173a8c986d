#include "vigil/rtos/task_stats.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <limits>
#include <thread>

namespace vigil::rtos {

namespace {

constexpr auto kRelease = std::memory_order_release;
constexpr auto kAcquire = std::memory_order_acquire;
constexpr auto kRelaxed = std::memory_order_relaxed;

// The writer is alone: a load + store is an increment without a locked RMW.
void bump(std::atomic<std::uint64_t>& counter, std::uint64_t by = 1) {
  counter.store(counter.load(kRelaxed) + by, kRelease);
}

}  // namespace

// ---- DurationHistogram ------------------------------------------------------

std::size_t DurationHistogram::bucketOf(TimeNs value_ns) {
  if (value_ns < 0) value_ns = 0;
  const auto v = static_cast<std::uint64_t>(value_ns);
  if (v < kSubBuckets) return static_cast<std::size_t>(v);
  const int top_bit = static_cast<int>(std::bit_width(v)) - 1;  // >= kSubBucketBits
  if (top_bit >= kMaxBits) return kBuckets - 1;
  const int shift = top_bit - kSubBucketBits;
  const auto sub = static_cast<std::size_t>((v >> shift) & (kSubBuckets - 1));
  return kSubBuckets + static_cast<std::size_t>(shift) * kSubBuckets + sub;
}

TimeNs DurationHistogram::bucketLowerNs(std::size_t bucket) {
  if (bucket < kSubBuckets) return static_cast<TimeNs>(bucket);
  if (bucket >= kBuckets - 1) return TimeNs{1} << kMaxBits;
  const std::size_t k = bucket - kSubBuckets;
  const auto shift = static_cast<int>(k / kSubBuckets);
  const auto sub = static_cast<TimeNs>(k % kSubBuckets);
  return (static_cast<TimeNs>(kSubBuckets) + sub) << shift;
}

TimeNs DurationHistogram::bucketUpperNs(std::size_t bucket) {
  if (bucket >= kBuckets - 1) return std::numeric_limits<TimeNs>::max();
  return bucketLowerNs(bucket + 1);
}

void DurationHistogram::record(TimeNs value_ns) {
  value_ns = std::max<TimeNs>(value_ns, 0);
  ++counts_[bucketOf(value_ns)];
  min_ns_ = count_ == 0 ? value_ns : std::min(min_ns_, value_ns);
  max_ns_ = std::max(max_ns_, value_ns);
  sum_ns_ += value_ns;
  ++count_;
}

TimeNs DurationHistogram::meanNs() const {
  return count_ == 0 ? 0 : sum_ns_ / static_cast<TimeNs>(count_);
}

TimeNs DurationHistogram::quantileNs(double q) const {
  if (count_ == 0) return 0;
  q = std::clamp(q, 0.0, 1.0);
  // The rank (1-based) of the quantile sample: ceil(q * n), at least 1.
  const auto rank =
      std::max<std::uint64_t>(1, static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(count_))));
  std::uint64_t seen = 0;
  for (std::size_t b = 0; b < kBuckets; ++b) {
    seen += counts_[b];
    if (seen >= rank) return std::clamp(bucketUpperNs(b) - 1, min_ns_, max_ns_);
  }
  return max_ns_;
}

// ---- TaskStats --------------------------------------------------------------

void TaskStats::AtomicHistogram::record(TimeNs value_ns) noexcept {
  value_ns = std::max<TimeNs>(value_ns, 0);
  bump(counts[DurationHistogram::bucketOf(value_ns)]);
  const std::uint64_t n = count.load(kRelaxed);
  if (n == 0 || value_ns < min_ns.load(kRelaxed)) min_ns.store(value_ns, kRelease);
  if (value_ns > max_ns.load(kRelaxed)) max_ns.store(value_ns, kRelease);
  sum_ns.store(sum_ns.load(kRelaxed) + value_ns, kRelease);
  count.store(n + 1, kRelease);
}

void TaskStats::AtomicHistogram::copyTo(DurationHistogram& out) const {
  for (std::size_t b = 0; b < DurationHistogram::kBuckets; ++b) out.counts_[b] = counts[b].load(kAcquire);
  out.count_ = count.load(kAcquire);
  out.min_ns_ = min_ns.load(kAcquire);
  out.max_ns_ = max_ns.load(kAcquire);
  out.sum_ns_ = sum_ns.load(kAcquire);
}

void TaskStats::recordCycle(TimeNs release_ns, TimeNs wake_ns, TimeNs end_ns, TimeNs deadline_ns,
                            std::uint64_t skipped_after) noexcept {
  const std::uint64_t seq = sequence_.load(kRelaxed);
  // Odd: a cycle is being written. The release stores below cannot move
  // above this store (each orders everything before it), which is what
  // makes a reader that saw any of them see the odd sequence.
  sequence_.store(seq + 1, kRelaxed);
  bump(releases_);
  if (end_ns > deadline_ns) bump(deadline_misses_);
  if (skipped_after > 0) bump(skipped_releases_, skipped_after);
  jitter_.record(wake_ns - release_ns);
  compute_.record(end_ns - wake_ns);
  sequence_.store(seq + 2, kRelease);
}

TaskStatsSnapshot TaskStats::snapshot() const {
  TaskStatsSnapshot s;
  for (unsigned attempt = 0;; ++attempt) {
    // After a few tries, let a preempted writer on this CPU finish.
    if (attempt >= 16) std::this_thread::yield();
    const std::uint64_t before = sequence_.load(kAcquire);
    if ((before & 1U) != 0) continue;  // a cycle's stores are in flight: a few ns
    s.releases = releases_.load(kAcquire);
    s.deadline_misses = deadline_misses_.load(kAcquire);
    s.skipped_releases = skipped_releases_.load(kAcquire);
    jitter_.copyTo(s.jitter);
    compute_.copyTo(s.compute);
    // The acquire loads above keep this load after them.
    if (sequence_.load(kRelaxed) == before) return s;
  }
}

TaskStatsSummary TaskStatsSnapshot::summary() const {
  TaskStatsSummary out;
  out.releases = releases;
  out.deadline_misses = deadline_misses;
  out.skipped_releases = skipped_releases;
  out.jitter_p50_ns = jitter.quantileNs(0.50);
  out.jitter_p99_ns = jitter.quantileNs(0.99);
  out.jitter_max_ns = jitter.maxNs();
  out.compute_p50_ns = compute.quantileNs(0.50);
  out.compute_p99_ns = compute.quantileNs(0.99);
  out.compute_max_ns = compute.maxNs();
  return out;
}

// ---- text -------------------------------------------------------------------

namespace {

double us(TimeNs ns) {
  return static_cast<double>(ns) / static_cast<double>(kNsPerUs);
}

}  // namespace

std::string formatStatsHeader() {
  char line[192];
  std::snprintf(line, sizeof line, "%-15s %10s %8s %8s | %10s %10s %10s | %10s %10s %10s", "task", "releases",
                "missed", "skipped", "jit p50", "jit p99", "jit max", "cpu p50", "cpu p99", "cpu max");
  return std::string(line) + "   (times in us)";
}

std::string formatStatsRow(std::string_view task_name, const TaskStatsSummary& s) {
  char line[192];
  std::snprintf(line, sizeof line, "%-15.*s %10llu %8llu %8llu | %10.1f %10.1f %10.1f | %10.1f %10.1f %10.1f",
                static_cast<int>(std::min<std::size_t>(task_name.size(), 15)), task_name.data(),
                static_cast<unsigned long long>(s.releases),
                static_cast<unsigned long long>(s.deadline_misses),
                static_cast<unsigned long long>(s.skipped_releases), us(s.jitter_p50_ns), us(s.jitter_p99_ns),
                us(s.jitter_max_ns), us(s.compute_p50_ns), us(s.compute_p99_ns), us(s.compute_max_ns));
  return line;
}

std::string formatStatsTable(const std::vector<std::pair<std::string, TaskStatsSummary>>& tasks) {
  std::string out = formatStatsHeader();
  out += '\n';
  for (const auto& [name, summary] : tasks) {
    out += formatStatsRow(name, summary);
    out += '\n';
  }
  return out;
}

}  // namespace vigil::rtos
