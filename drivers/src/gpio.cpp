#include "vigil/drivers/gpio.hpp"

namespace vigil::drivers {

const char* toString(GpioOutput line) {
  switch (line) {
    case GpioOutput::kAlarmLamp:
      return "alarm_lamp";
    case GpioOutput::kFaultLamp:
      return "fault_lamp";
    case GpioOutput::kSiren:
      return "siren";
  }
  return "?";
}

const char* toString(GpioButton button) {
  switch (button) {
    case GpioButton::kTeach:
      return "teach";
    case GpioButton::kPatrol:
      return "patrol";
    case GpioButton::kReset:
      return "reset";
  }
  return "?";
}

bool ButtonDebouncer::edge(GpioButton button, bool active, std::int64_t stamp_ns) {
  const auto i = static_cast<std::size_t>(button);
  const bool bounce = seen_[i] && stamp_ns - last_edge_ns_[i] < debounce_ns_;
  seen_[i] = true;
  last_edge_ns_[i] = stamp_ns;
  if (bounce) return false;
  // A settled edge: the line's new level. A press is a settled active edge
  // while the button was up.
  const bool press = active && !pressed_[i];
  pressed_[i] = active;
  return press;
}

}  // namespace vigil::drivers
