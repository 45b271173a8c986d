#pragma once
// Gamepad: one interface for the evdev backend and the scripted (sim) pad,
// and the teleop mapping from stick and buttons to a velocity wish, after
// ROS teleop_twist_joy (enable/turbo buttons, per-axis scales) with
// joy_node's rescaled deadzone.
#include <array>
#include <cstdint>
#include <type_traits>

#include "vigil/drivers/lifecycle.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::drivers {

constexpr std::size_t kJoystickAxes = 8;
constexpr std::size_t kJoystickButtons = 32;

// Axes follow the ROS joy convention: -1..1 with + = stick up / stick left
// (evdev reports negative for up and left: the evdev backend flips them).
struct JoystickState {
  std::int64_t stamp_ns = 0;  // time of the last change (evdev sends events only on change)
  std::array<float, kJoystickAxes> axes{};
  std::uint32_t buttons = 0;  // bit i = button i held
  bool connected = false;     // false: device gone, every field above is stale
};
static_assert(std::is_trivially_copyable_v<JoystickState> && std::is_standard_layout_v<JoystickState>);

constexpr bool buttonHeld(const JoystickState& state, int button) {
  return button >= 0 && button < static_cast<int>(kJoystickButtons) &&
         ((state.buttons >> static_cast<unsigned>(button)) & 1U) != 0;
}

class Joystick {
 public:
  virtual ~Joystick() = default;
  Joystick() = default;
  Joystick(const Joystick&) = delete;
  Joystick& operator=(const Joystick&) = delete;

  virtual Expected<void> configure() = 0;
  virtual Expected<void> activate() = 0;
  virtual Expected<void> deactivate() = 0;
  virtual LifecycleState state() const = 0;
  // Fills `state` with the newest pad state; false when not ACTIVE or nothing
  // was read yet. Never blocks.
  virtual bool latest(JoystickState& state) const = 0;
  // The firmware's io task calls it every period: a backend with a device
  // to read (evdev) does its non-blocking reads here; never blocks, never
  // allocates. The scripted pad needs none.
  virtual void service(std::int64_t now_ns) { static_cast<void>(now_ns); }
};

struct TeleopCommand {
  std::int64_t stamp_ns = 0;  // the joystick state's stamp
  double linear_mps = 0.0;
  double angular_radps = 0.0;
  bool enabled = false;  // deadman held on a connected pad; false: the command is zero
};
static_assert(std::is_trivially_copyable_v<TeleopCommand>);

// teleop_twist_joy's parameters with its defaults; one deviation: the turbo
// button only selects the turbo scales, the deadman must be held as well
// (in teleop_twist_joy the turbo button alone drives, and a deadman that can
// be bypassed is not one).
struct TeleopMapping {
  int axis_linear = 1;
  int axis_angular = 0;
  double scale_linear = 0.5;   // m/s at full stick
  double scale_angular = 0.5;  // rad/s at full stick
  double scale_linear_turbo = 1.0;
  double scale_angular_turbo = 1.0;
  int enable_button = 0;         // the deadman
  int enable_turbo_button = -1;  // -1: no turbo
  // joy_node: |axis| <= deadzone reads 0, beyond it the rest is rescaled to
  // 0..1 so the command has no step at the deadzone's edge.
  double deadzone = 0.05;

  // Error for axes/buttons out of range, non-finite or negative scales,
  // deadzone outside [0, 1).
  Expected<void> validate() const;

  // The velocity wish of `state`. Deadman released or pad disconnected: a
  // zero command with enabled = false, from this very call.
  TeleopCommand map(const JoystickState& state) const;

  // The inverse, for scripted pads: sets the linear and angular axes and the
  // deadman (and turbo) bits of `state` so that map(state) gives back
  // (linear, angular) to float precision. A wish beyond full stick is
  // clamped to full stick. Other axes and buttons are left as they are.
  void express(double linear_mps, double angular_radps, bool turbo, JoystickState& state) const;

  // Raw axis value through the deadzone (joy_node's rescale) and back.
  double applyDeadzone(double axis) const;
  double removeDeadzone(double value) const;
};

}  // namespace vigil::drivers
