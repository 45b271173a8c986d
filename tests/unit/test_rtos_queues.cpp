// The lock-free hand-offs between real-time tasks (SpscQueue, LatestBuffer)
// and the priority-inheritance mutex: order, bounds, whole values under two
// threads (run these under the tsan preset too), and no heap.
#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <mutex>
#include <thread>
#include <type_traits>

#include "allocation_counter.hpp"
#include "vigil/rtos/latest_buffer.hpp"
#include "vigil/rtos/pi_mutex.hpp"
#include "vigil/rtos/spsc_queue.hpp"

namespace {

using vigil::rtos::LatestBuffer;
using vigil::rtos::PiMutex;
using vigil::rtos::SpscQueue;

// ---- SpscQueue ----------------------------------------------------------------

TEST(SpscQueue, FifoOrderFullAndEmpty) {
  SpscQueue<int, 4> q;
  int out = -1;
  EXPECT_TRUE(q.empty());
  EXPECT_FALSE(q.tryPop(out));
  EXPECT_EQ(out, -1) << "a failed pop leaves the output alone";
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(q.tryPush(i));
  EXPECT_EQ(q.size(), 4u) << "all Capacity slots are usable";
  EXPECT_FALSE(q.tryPush(99));
  EXPECT_FALSE(q.tryPush(100));
  EXPECT_EQ(q.dropped(), 2u);
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(q.tryPop(out));
    EXPECT_EQ(out, i);
  }
  EXPECT_FALSE(q.tryPop(out));
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(q.dropped(), 2u);
}

TEST(SpscQueue, WrapsAroundManyTimes) {
  SpscQueue<std::uint32_t, 8> q;
  std::uint32_t next_in = 0;
  std::uint32_t next_out = 0;
  // Uneven push/pop batches so head and tail cross the end of the storage
  // at every offset.
  for (int round = 0; round < 1000; ++round) {
    const int pushes = 1 + round % 7;
    for (int i = 0; i < pushes; ++i)
      if (q.tryPush(next_in)) ++next_in;
    const int pops = 1 + (round * 3) % 7;
    for (int i = 0; i < pops; ++i) {
      std::uint32_t v = 0;
      if (!q.tryPop(v)) break;
      ASSERT_EQ(v, next_out);
      ++next_out;
    }
    ASSERT_EQ(q.size(), next_in - next_out);
    ASSERT_LE(q.size(), q.capacity());
  }
  EXPECT_GT(next_out, 8u * 100u);
}

TEST(SpscQueue, CopiesTriviallyCopyableStructs) {
  struct Sample {
    std::int64_t t_ns;
    double v[3];
  };
  static_assert(std::is_trivially_copyable_v<Sample>);
  SpscQueue<Sample, 2> q;
  EXPECT_TRUE(q.tryPush({42, {1.0, 2.0, 3.0}}));
  Sample s{};
  ASSERT_TRUE(q.tryPop(s));
  EXPECT_EQ(s.t_ns, 42);
  EXPECT_EQ(s.v[2], 3.0);
}

TEST(SpscQueue, IndicesOfProducerAndConsumerOnSeparateCacheLines) {
  // Storage inside the object; at least three lines (consumer, producer, slots).
  EXPECT_GE(sizeof(SpscQueue<std::uint8_t, 2>), 3 * vigil::rtos::kCacheLineBytes);
  EXPECT_EQ(alignof(SpscQueue<std::uint8_t, 2>), vigil::rtos::kCacheLineBytes);
}

constexpr std::uint64_t kStressCount = 1'000'000;

TEST(SpscQueue, TwoThreadsDroppingWhenFullLoseOnlyWhatTheyCount) {
  SpscQueue<std::uint64_t, 1024> q;
  std::atomic<bool> done{false};
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kStressCount; ++i) {
      q.tryPush(i);  // a real-time producer: never waits, drops when full
      if ((i & 0xFFF) == 0) std::this_thread::yield();
    }
    done.store(true, std::memory_order_release);
  });
  std::uint64_t received = 0;
  std::uint64_t gaps = 0;
  std::uint64_t expected = 0;
  bool in_order = true;
  for (;;) {
    std::uint64_t v = 0;
    if (q.tryPop(v)) {
      if (v < expected) in_order = false;
      gaps += v - expected;
      expected = v + 1;
      ++received;
      continue;
    }
    if (done.load(std::memory_order_acquire) && q.empty()) break;
    std::this_thread::yield();
  }
  producer.join();
  gaps += kStressCount - expected;  // dropped at the very end
  EXPECT_TRUE(in_order);
  EXPECT_EQ(received + q.dropped(), kStressCount);
  EXPECT_EQ(gaps, q.dropped()) << "every missing number is a counted drop";
  EXPECT_GT(received, 0u);
}

TEST(SpscQueue, TwoThreadsRetryingDeliverEverythingInOrder) {
  SpscQueue<std::uint64_t, 256> q;
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kStressCount; ++i)
      while (!q.tryPush(i)) std::this_thread::yield();
  });
  std::uint64_t expected = 0;
  std::uint64_t wrong = 0;
  while (expected < kStressCount) {
    std::uint64_t v = 0;
    if (!q.tryPop(v)) {
      std::this_thread::yield();
      continue;
    }
    if (v != expected) ++wrong;
    expected = v + 1;
  }
  producer.join();
  EXPECT_EQ(wrong, 0u);
  EXPECT_TRUE(q.empty());
}

// ---- LatestBuffer -------------------------------------------------------------

// A value that is easy to tear and easy to check: every word derives from seq.
struct Frame {
  std::uint64_t seq = 0;
  std::array<std::uint64_t, 15> payload{};

  static Frame make(std::uint64_t seq) {
    Frame f;
    f.seq = seq;
    for (std::size_t i = 0; i < f.payload.size(); ++i) f.payload[i] = seq * 2654435761u + i;
    return f;
  }
  bool consistent() const {
    for (std::size_t i = 0; i < payload.size(); ++i)
      if (payload[i] != seq * 2654435761u + i) return false;
    return true;
  }
};

TEST(LatestBuffer, TryReadOnlyWhenSomethingNew) {
  LatestBuffer<Frame> buffer;
  Frame f;
  EXPECT_FALSE(buffer.hasNew());
  EXPECT_FALSE(buffer.tryRead(f));
  EXPECT_EQ(buffer.read().seq, 0u) << "value-initialised before the first publish";
  buffer.publish(Frame::make(1));
  EXPECT_TRUE(buffer.hasNew());
  ASSERT_TRUE(buffer.tryRead(f));
  EXPECT_EQ(f.seq, 1u);
  EXPECT_FALSE(buffer.tryRead(f)) << "read once, not new any more";
  EXPECT_EQ(buffer.read().seq, 1u) << "read() still returns the newest";
}

TEST(LatestBuffer, ReaderSkipsToTheNewest) {
  LatestBuffer<Frame> buffer;
  for (std::uint64_t s = 1; s <= 5; ++s) buffer.publish(Frame::make(s));
  Frame f;
  ASSERT_TRUE(buffer.tryRead(f));
  EXPECT_EQ(f.seq, 5u);
  EXPECT_TRUE(f.consistent());
  EXPECT_FALSE(buffer.tryRead(f));
  buffer.publish(Frame::make(6));
  EXPECT_EQ(buffer.read().seq, 6u);
  EXPECT_FALSE(buffer.hasNew());
}

TEST(LatestBuffer, TwoThreadsReaderAlwaysSeesWholeNewerValues) {
  constexpr std::uint64_t kPublishes = 300'000;
  LatestBuffer<Frame> buffer;
  std::thread writer([&] {
    for (std::uint64_t s = 1; s <= kPublishes; ++s) {
      buffer.publish(Frame::make(s));
      if ((s & 0x3FF) == 0) std::this_thread::yield();
    }
  });
  std::uint64_t last = 0;
  std::uint64_t reads = 0;
  std::uint64_t torn = 0;
  std::uint64_t backwards = 0;
  while (last < kPublishes) {
    Frame f;
    if (!buffer.tryRead(f)) {
      std::this_thread::yield();
      continue;
    }
    ++reads;
    if (!f.consistent()) ++torn;
    if (f.seq <= last) ++backwards;
    last = f.seq;
  }
  writer.join();
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(backwards, 0u) << "each tryRead that returns true gives a newer value";
  EXPECT_EQ(last, kPublishes) << "the last value published is never lost";
  EXPECT_GT(reads, 0u);
}

// ---- PiMutex ------------------------------------------------------------------

TEST(PiMutex, HasPriorityInheritanceOnLinux) {
  PiMutex m;
  EXPECT_TRUE(m.priorityInheritance());
}

TEST(PiMutex, LockUnlockTryLock) {
  PiMutex m;
  m.lock();
  bool other_got_it = true;
  std::thread([&] { other_got_it = m.try_lock(); }).join();
  EXPECT_FALSE(other_got_it) << "held by this thread";
  m.unlock();
  ASSERT_TRUE(m.try_lock());
  m.unlock();
  {
    std::unique_lock<PiMutex> lock(m, std::try_to_lock);
    EXPECT_TRUE(lock.owns_lock());
  }
  { const std::lock_guard<PiMutex> guard(m); }
  std::scoped_lock both(m);
}

TEST(PiMutex, TwoThreadsCountUnderTheLock) {
  constexpr int kIncrements = 100'000;
  PiMutex m;
  std::int64_t counter = 0;  // plain: the mutex is the only protection
  auto work = [&] {
    for (int i = 0; i < kIncrements; ++i) {
      const std::lock_guard<PiMutex> guard(m);
      ++counter;
    }
  };
  std::thread a(work);
  std::thread b(work);
  a.join();
  b.join();
  EXPECT_EQ(counter, 2 * kIncrements);
}

// ---- no heap ------------------------------------------------------------------

// Where an allocation escapes to, so the compiler cannot elide it.
void* volatile g_sink = nullptr;

TEST(RtosQueuesAllocation, CounterSeesAllocations) {
  vigil::test::AllocationScope scope;
  auto* p = new std::array<int, 64>{};
  g_sink = p;
  const auto n = scope.count();
  delete p;
  EXPECT_GE(n, 1u) << "the counter itself must be able to fail";
}

TEST(RtosQueuesAllocation, PushPopPublishReadAllocateNothing) {
  SpscQueue<Frame, 64> q;
  LatestBuffer<Frame> buffer;
  PiMutex m;
  std::uint64_t sum = 0;
  std::uint64_t allocations = 0;
  {
    vigil::test::AllocationScope scope;
    for (std::uint64_t i = 0; i < 1000; ++i) {
      const Frame f = Frame::make(i);
      q.tryPush(f);
      q.tryPush(f);
      Frame out;
      if (q.tryPop(out)) sum += out.seq;
      buffer.publish(f);
      if (buffer.tryRead(out)) sum += out.seq;
      sum += buffer.read().seq;
      const std::lock_guard<PiMutex> guard(m);
      sum += q.size();
    }
    allocations = scope.count();
  }
  EXPECT_EQ(allocations, 0u);
  EXPECT_GT(sum, 0u);
  EXPECT_GT(q.dropped(), 0u) << "the full path was exercised";
}

}  // namespace
