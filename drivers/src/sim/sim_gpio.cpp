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

void SimGpioButtons::press(GpioButton button, std::int64_t stamp_ns) {
  const std::lock_guard<std::mutex> lock(mutex_);
  // Bounce: active, inactive, active within 2 ms, then released 150 ms later.
  const std::int64_t edges[][2] = {{1, 0}, {0, 700'000}, {1, 1'400'000}, {0, 150'000'000}};
  for (const auto& e : edges) {
    if (!debouncer_.edge(button, e[0] != 0, stamp_ns + e[1])) continue;
    if (count_ == kCapacity) {
      ++dropped_;
      continue;
    }
    ring_[(head_ + count_) % kCapacity] = {button, stamp_ns + e[1]};
    ++count_;
  }
}

bool SimGpioButtons::nextPress(ButtonPress& press) {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (count_ == 0) return false;
  press = ring_[head_];
  head_ = (head_ + 1) % kCapacity;
  --count_;
  return true;
}

std::size_t SimGpioButtons::dropped() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return dropped_;
}

}  // namespace vigil::drivers::sim
