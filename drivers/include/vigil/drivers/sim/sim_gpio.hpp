#pragma once
// Simulated GPIO lines. Outputs keep their state and every change with its
// time, so tests and `vigil sim` can assert what the lamps and the siren did.
// Buttons are pressed by a simulated operator: each press is a bouncing
// contact (edges within a few ms), debounced as a real backend would.
#include <array>
#include <cstdint>
#include <mutex>
#include <vector>

#include "vigil/drivers/gpio.hpp"

namespace vigil::drivers::sim {

struct GpioChange {
  std::int64_t stamp_ns = 0;
  GpioOutput line = GpioOutput::kAlarmLamp;
  bool active = false;
};

class SimGpioOutputs final : public GpioOutputs {
 public:
  SimGpioOutputs() { changes_.reserve(4096); }
  void set(GpioOutput line, bool active, std::int64_t stamp_ns) override;
  bool get(GpioOutput line) const override { return state_[static_cast<std::size_t>(line)]; }
  // Every change of a line (setting a line to the state it has is not one).
  const std::vector<GpioChange>& changes() const { return changes_; }
  // How many times the line went active.
  int activations(GpioOutput line) const;

 private:
  std::array<bool, kGpioOutputCount> state_{};
  std::vector<GpioChange> changes_;
};

class SimGpioButtons final : public GpioButtons {
 public:
  static constexpr std::size_t kCapacity = 64;
  // The operator presses `button` at `stamp_ns` (and lets go 150 ms later);
  // the contact bounces three times in the first 2 ms. Thread-safe against
  // nextPress(): the operator may be another thread. Presses beyond
  // kCapacity unread are dropped (counted).
  void press(GpioButton button, std::int64_t stamp_ns);
  bool nextPress(ButtonPress& press) override;
  std::size_t dropped() const;

 private:
  mutable std::mutex mutex_;
  ButtonDebouncer debouncer_;
  std::array<ButtonPress, kCapacity> ring_{};
  std::size_t head_ = 0;
  std::size_t count_ = 0;
  std::size_t dropped_ = 0;
};

}  // namespace vigil::drivers::sim
