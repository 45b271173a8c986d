#pragma once
// GPIO outputs of the robot: the alarm lamp, the fault lamp and the siren
// (docs/architecture.md). One interface; backends: the simulated lines here
// (drivers/sim/sim_gpio.hpp) and, with the drivers issue, libgpiod. Lines
// are named by their role, not by chip and offset: the backend's
// configuration maps roles to lines and handles active-low wiring, so
// `active = true` always means lamp lit / siren sounding.
#include <array>
#include <cstdint>

namespace vigil::drivers {

enum class GpioOutput : std::uint8_t { kAlarmLamp, kFaultLamp, kSiren };
inline constexpr std::size_t kGpioOutputCount = 3;

const char* toString(GpioOutput line);

class GpioOutputs {
 public:
  virtual ~GpioOutputs() = default;
  // Drives the line; never blocks (a backend that cannot reach its device
  // counts the failure and reports it in its health).
  virtual void set(GpioOutput line, bool active, std::int64_t stamp_ns) = 0;
  // The state last driven.
  virtual bool get(GpioOutput line) const = 0;
};

// The outputs that a mission state wants (the firmware's io task applies
// them). Safe default everywhere: everything off.
struct OutputPattern {
  std::array<bool, kGpioOutputCount> active{};
  bool operator==(const OutputPattern&) const = default;
};

}  // namespace vigil::drivers
