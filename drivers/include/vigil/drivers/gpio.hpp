#pragma once
// GPIO lines of the robot: the buttons (teach / patrol / reset) in, the
// alarm lamp, the fault lamp and the siren out (docs/architecture.md). One
// interface each; backends: the simulated lines here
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

enum class GpioButton : std::uint8_t { kTeach, kPatrol, kReset };
inline constexpr std::size_t kGpioButtonCount = 3;

const char* toString(GpioButton button);

struct ButtonPress {
  GpioButton button = GpioButton::kTeach;
  std::int64_t stamp_ns = 0;  // the accepted edge
};

class GpioButtons {
 public:
  virtual ~GpioButtons() = default;
  // The next debounced press, oldest first; false when there is none. Never
  // blocks (the io task polls it).
  virtual bool nextPress(ButtonPress& press) = 0;
};

// Debouncing for edge events (contacts bounce for a few ms): a press is the
// first active edge of a line; further edges of that line within
// `debounce_ns` of the last edge are bounce. Backends feed it every edge they
// see, so a press is reported at its first edge, without delay.
class ButtonDebouncer {
 public:
  explicit ButtonDebouncer(std::int64_t debounce_ns = 30'000'000) : debounce_ns_(debounce_ns) {}
  // Returns true when this edge is a new press.
  bool edge(GpioButton button, bool active, std::int64_t stamp_ns);

 private:
  std::int64_t debounce_ns_;
  std::array<std::int64_t, kGpioButtonCount> last_edge_ns_{};
  std::array<bool, kGpioButtonCount> seen_{};
  std::array<bool, kGpioButtonCount> pressed_{};
};

// The outputs that a mission state wants (the firmware's io task applies
// them). Safe default everywhere: everything off.
struct OutputPattern {
  std::array<bool, kGpioOutputCount> active{};
  bool operator==(const OutputPattern&) const = default;
};

}  // namespace vigil::drivers
