#pragma once
// Simulated GPIO output lines: keep their state and every change with its
// time, so tests and `vigil sim` can assert what the lamps and the siren did.
#include <array>
#include <cstdint>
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

}  // namespace vigil::drivers::sim
