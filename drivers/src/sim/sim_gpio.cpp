#include "vigil/drivers/sim/sim_gpio.hpp"

namespace vigil::drivers::sim {

void SimGpioOutputs::set(GpioOutput line, bool active, std::int64_t stamp_ns) {
  bool& state = state_[static_cast<std::size_t>(line)];
  if (state == active) return;
  state = active;
  changes_.push_back({stamp_ns, line, active});
}

int SimGpioOutputs::activations(GpioOutput line) const {
  int n = 0;
  for (const GpioChange& c : changes_) n += c.line == line && c.active ? 1 : 0;
  return n;
}

}  // namespace vigil::drivers::sim
