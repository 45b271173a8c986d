// The hand-offs between real-time tasks against what they replace: a
// std::mutex around a std::deque (the queue) and a std::mutex around a value
// (the latest buffer). Single-thread round trips measure the cost of one
// operation without contention; the two-thread runs measure a producer and
// a consumer on two cores (fresh_reads tells whether the two threads really
// overlapped: on a loaded machine they may take turns, and the figure then
// means little). Compare within one run (the machine is shared):
//   bench_rtos_queues --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <array>
#include <cstdint>
#include <deque>
#include <mutex>
#include <thread>

#include "vigil/rtos/latest_buffer.hpp"
#include "vigil/rtos/spsc_queue.hpp"

namespace {

using vigil::rtos::LatestBuffer;
using vigil::rtos::SpscQueue;

// About the size of an odometry sample or a navigation-state summary.
struct Sample {
  std::uint64_t seq = 0;
  std::array<double, 7> values{};
};

class MutexDeque {
 public:
  bool tryPush(const Sample& s) {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (queue_.size() >= 1024) return false;
    queue_.push_back(s);
    return true;
  }
  bool tryPop(Sample& out) {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (queue_.empty()) return false;
    out = queue_.front();
    queue_.pop_front();
    return true;
  }

 private:
  std::mutex mutex_;
  std::deque<Sample> queue_;
};

class MutexLatest {
 public:
  void publish(const Sample& s) {
    const std::lock_guard<std::mutex> lock(mutex_);
    value_ = s;
    fresh_ = true;
  }
  bool tryRead(Sample& out) {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (!fresh_) return false;
    out = value_;
    fresh_ = false;
    return true;
  }

 private:
  std::mutex mutex_;
  Sample value_;
  bool fresh_ = false;
};

// ---- one thread: push then pop ---------------------------------------------

template <typename Queue>
void queueRoundTrip(benchmark::State& state) {
  static Queue q;  // static: SpscQueue<Sample, 1024> is ~66 KiB, too big for a comfortable stack frame
  Sample in;
  Sample out;
  for (auto _ : state) {
    ++in.seq;
    q.tryPush(in);
    q.tryPop(out);
    benchmark::DoNotOptimize(out);
  }
}
BENCHMARK_TEMPLATE(queueRoundTrip, SpscQueue<Sample, 1024>)->Name("queue_roundtrip/spsc");
BENCHMARK_TEMPLATE(queueRoundTrip, MutexDeque)->Name("queue_roundtrip/mutex_deque");

template <typename Latest>
void latestRoundTrip(benchmark::State& state) {
  static Latest buffer;
  Sample in;
  Sample out;
  for (auto _ : state) {
    ++in.seq;
    buffer.publish(in);
    buffer.tryRead(out);
    benchmark::DoNotOptimize(out);
  }
}
BENCHMARK_TEMPLATE(latestRoundTrip, LatestBuffer<Sample>)->Name("latest_roundtrip/triple_buffer");
BENCHMARK_TEMPLATE(latestRoundTrip, MutexLatest)->Name("latest_roundtrip/mutex_value");

// ---- two threads: thread 0 produces, thread 1 consumes -----------------------

template <typename Queue>
void queueTwoThreads(benchmark::State& state) {
  static Queue q;
  Sample s;
  for (auto _ : state) {
    if (state.thread_index() == 0) {
      ++s.seq;
      while (!q.tryPush(s)) std::this_thread::yield();
    } else {
      while (!q.tryPop(s)) std::this_thread::yield();
      benchmark::DoNotOptimize(s);
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK_TEMPLATE(queueTwoThreads, SpscQueue<Sample, 1024>)
    ->Name("queue_2threads/spsc")
    ->Threads(2)
    ->UseRealTime();
BENCHMARK_TEMPLATE(queueTwoThreads, MutexDeque)
    ->Name("queue_2threads/mutex_deque")
    ->Threads(2)
    ->UseRealTime();

template <typename Latest>
void latestTwoThreads(benchmark::State& state) {
  static Latest buffer;
  Sample s;
  std::uint64_t fresh_reads = 0;
  for (auto _ : state) {
    if (state.thread_index() == 0) {
      ++s.seq;
      buffer.publish(s);
    } else {
      if (buffer.tryRead(s)) ++fresh_reads;
      benchmark::DoNotOptimize(s);
    }
  }
  if (state.thread_index() == 1) state.counters["fresh_reads"] = static_cast<double>(fresh_reads);
}
BENCHMARK_TEMPLATE(latestTwoThreads, LatestBuffer<Sample>)
    ->Name("latest_2threads/triple_buffer")
    ->Threads(2)
    ->UseRealTime();
BENCHMARK_TEMPLATE(latestTwoThreads, MutexLatest)
    ->Name("latest_2threads/mutex_value")
    ->Threads(2)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
