#pragma once
// Lock-free bounded queue between exactly one producer thread and exactly one
// consumer thread: how a real-time task hands samples (odometry, events) to
// another without a mutex it could be blocked on (priority inversion) and
// without the heap (the storage is inside the object).
//
// Neither side ever blocks or spins: tryPush() on a full queue drops the new
// element and counts it (a real-time producer must not wait for a slow
// consumer; the count tells the consumer it missed data), tryPop() on an
// empty queue returns false.
//
// The indices only grow (they wrap at 2^64, a multiple of the power-of-two
// capacity, so `index & mask` stays right) and tail - head is the fill level:
// all Capacity slots are usable. The producer publishes a slot with a
// release store of tail_ after writing it; the consumer acquires tail_ before
// reading it, and gives the slot back with a release store of head_. Each
// side keeps a private copy of the other's index and re-reads the shared one
// only when the copy says full/empty, so in steady state a push or a pop
// touches one shared cache line, not two.
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "vigil/rtos/cache_line.hpp"

namespace vigil::rtos {

template <typename T, std::size_t Capacity>
class SpscQueue {
  static_assert(std::is_trivially_copyable_v<T>,
                "SpscQueue copies elements as bytes: T must be trivially copyable");
  static_assert(std::is_default_constructible_v<T>, "the slots are constructed up front");
  static_assert(Capacity >= 2 && (Capacity & (Capacity - 1)) == 0, "Capacity must be a power of two >= 2");

 public:
  using value_type = T;

  SpscQueue() = default;
  SpscQueue(const SpscQueue&) = delete;
  SpscQueue& operator=(const SpscQueue&) = delete;

  static constexpr std::size_t capacity() { return Capacity; }

  // Producer thread only. False (and one more dropped()) when full.
  bool tryPush(const T& value) {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail - head_cache_ == Capacity) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (tail - head_cache_ == Capacity) {
        // Only the producer writes dropped_: load + store, no locked RMW.
        dropped_.store(dropped_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
        return false;
      }
    }
    slots_[tail & kMask] = value;
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }

  // Consumer thread only. False when empty (`out` untouched).
  bool tryPop(T& out) {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head == tail_cache_) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (head == tail_cache_) return false;
    }
    out = slots_[head & kMask];
    head_.store(head + 1, std::memory_order_release);
    return true;
  }

  // Any thread: a snapshot, exact only when neither side is moving.
  std::size_t size() const {
    const std::size_t head = head_.load(std::memory_order_acquire);
    const std::size_t tail = tail_.load(std::memory_order_acquire);
    // Read head first: tail only grows, so tail - head cannot underflow.
    return tail - head;
  }
  bool empty() const { return size() == 0; }

  // Any thread: pushes refused because the queue was full, since construction.
  std::uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }

 private:
  static constexpr std::size_t kMask = Capacity - 1;

  // Consumer's line: its index (read by the producer when it looks full) and
  // its private copy of the producer's.
  alignas(kCacheLineBytes) std::atomic<std::size_t> head_{0};
  std::size_t tail_cache_ = 0;
  // Producer's line.
  alignas(kCacheLineBytes) std::atomic<std::size_t> tail_{0};
  std::size_t head_cache_ = 0;
  std::atomic<std::uint64_t> dropped_{0};
  alignas(kCacheLineBytes) std::array<T, Capacity> slots_{};
};

}  // namespace vigil::rtos
