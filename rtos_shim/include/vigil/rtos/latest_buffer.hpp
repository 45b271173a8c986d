#pragma once
// "The newest value, never a torn one": a triple buffer between one writer
// thread and one reader thread, for state where only the latest matters (the
// navigation state the anomaly task reads, the latest camera metadata).
// Unlike a queue, a slow reader never makes the writer drop or wait: it just
// skips to the newest value.
//
// Three slots: the writer owns one (back), the reader owns one (front), the
// third (middle) is in the shared index word with a "fresh" bit. publish()
// fills the back slot and swaps it into the middle with one atomic exchange;
// tryRead() swaps the middle with its front slot only if the fresh bit is set.
// Both are wait-free (one exchange, no loop) and neither side can ever touch
// the slot the other is copying, so a value is always read whole. The
// exchange is acq_rel on both sides: release publishes the bytes written (or
// hands back a slot the reader has finished copying), acquire takes them.
#include <array>
#include <atomic>
#include <cstdint>
#include <type_traits>

#include "vigil/rtos/cache_line.hpp"

namespace vigil::rtos {

template <typename T>
class LatestBuffer {
  static_assert(std::is_trivially_copyable_v<T>,
                "LatestBuffer copies values as bytes: T must be trivially copyable");
  static_assert(std::is_default_constructible_v<T>, "the slots are constructed up front");

 public:
  LatestBuffer() = default;
  LatestBuffer(const LatestBuffer&) = delete;
  LatestBuffer& operator=(const LatestBuffer&) = delete;

  // Writer thread only. Never blocks; overwrites a value nobody read yet.
  void publish(const T& value) {
    slots_[back_].value = value;
    const std::uint32_t previous = middle_.exchange(back_ | kFresh, std::memory_order_acq_rel);
    back_ = previous & kIndexMask;
  }

  // Reader thread only. True, with the newest value in `out`, when something
  // was published since the last tryRead()/read(); false (`out` untouched)
  // otherwise.
  bool tryRead(T& out) {
    if (!take()) return false;
    out = slots_[front_].value;
    return true;
  }

  // Reader thread only. The newest value published (taking it if fresh), or
  // a value-initialised T before the first publish().
  T read() {
    take();
    return slots_[front_].value;
  }

  // Reader thread only: would tryRead() return true now?
  bool hasNew() const { return (middle_.load(std::memory_order_relaxed) & kFresh) != 0; }

 private:
  static constexpr std::uint32_t kIndexMask = 0x3;
  static constexpr std::uint32_t kFresh = 0x4;

  bool take() {
    if (!hasNew()) return false;
    const std::uint32_t previous = middle_.exchange(front_, std::memory_order_acq_rel);
    front_ = previous & kIndexMask;
    return true;
  }

  // Each slot on its own line(s): the writer filling one must not
  // invalidate the line the reader is copying from.
  struct alignas(kCacheLineBytes) Slot {
    T value{};
  };
  std::array<Slot, 3> slots_{};
  alignas(kCacheLineBytes) std::atomic<std::uint32_t> middle_{1};  // slot 1, nothing fresh
  alignas(kCacheLineBytes) std::uint32_t back_ = 0;                // the writer's
  alignas(kCacheLineBytes) std::uint32_t front_ = 2;               // the reader's
};

}  // namespace vigil::rtos
