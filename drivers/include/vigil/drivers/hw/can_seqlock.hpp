#pragma once
// A one-writer, many-reader cell for a small trivially copyable value: how
// the hardware drivers hand the newest odometry / pad state from the io task
// (which calls service()) to the control and safety tasks (which call
// latestOdometry() / latest()), and a command the other way, without a lock
// either side could be blocked on and without the heap.
//
// A sequence lock whose payload is stored as atomic words, so that a
// reader racing the writer reads torn words *without* a data race and then
// sees the sequence change and retries. The writer never waits; a reader
// retries a bounded number of times (the writer holds the odd sequence for a
// few dozen stores) and reports failure rather than spinning for ever.
//
// Used by every driver in drivers/hw (the name follows the file patterns of
// the CAN driver that needed it first); a candidate for rtos_shim.
#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <type_traits>

namespace vigil::drivers::hw {

template <typename T>
class SeqlockCell {
  static_assert(std::is_trivially_copyable_v<T>, "SeqlockCell copies values as bytes");
  static constexpr std::size_t kWords = (sizeof(T) + sizeof(std::uint64_t) - 1) / sizeof(std::uint64_t);

 public:
  SeqlockCell() = default;
  SeqlockCell(const SeqlockCell&) = delete;
  SeqlockCell& operator=(const SeqlockCell&) = delete;

  // Writer (one thread) only.
  void store(const T& value) {
    std::array<std::uint64_t, kWords> buffer{};
    std::memcpy(buffer.data(), &value, sizeof(T));
    const std::uint64_t seq = seq_.load(std::memory_order_relaxed);
    seq_.store(seq + 1, std::memory_order_relaxed);
    // Release stores rather than a fence (ThreadSanitizer does not model
    // fences): a reader that sees any new word also sees the odd sequence.
    for (std::size_t i = 0; i < kWords; ++i) words_[i].store(buffer[i], std::memory_order_release);
    seq_.store(seq + 2, std::memory_order_release);
  }

  // Any thread. False when nothing was stored yet, or (practically never)
  // when the writer kept rewriting through every retry.
  bool load(T& out) const {
    for (int attempt = 0; attempt < kMaxAttempts; ++attempt) {
      const std::uint64_t before = seq_.load(std::memory_order_acquire);
      if (before == 0) return false;
      if ((before & 1U) != 0) continue;
      std::array<std::uint64_t, kWords> buffer{};
      // Acquire loads: the sequence is re-read after every word.
      for (std::size_t i = 0; i < kWords; ++i) buffer[i] = words_[i].load(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == before) {
        std::memcpy(static_cast<void*>(&out), buffer.data(), sizeof(T));
        return true;
      }
    }
    return false;
  }

  bool empty() const { return seq_.load(std::memory_order_acquire) == 0; }

 private:
  static constexpr int kMaxAttempts = 1000;
  std::atomic<std::uint64_t> seq_{0};  // 64 bits: never wraps back to 0 (empty)
  std::array<std::atomic<std::uint64_t>, kWords> words_{};
};

}  // namespace vigil::drivers::hw
