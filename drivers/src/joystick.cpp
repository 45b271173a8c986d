#include "vigil/drivers/joystick.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace vigil::drivers {

namespace {
bool axisOk(int axis) {
  return axis >= 0 && axis < static_cast<int>(kJoystickAxes);
}
bool buttonOk(int button) {
  return button >= 0 && button < static_cast<int>(kJoystickButtons);
}
bool scaleOk(double scale) {
  return std::isfinite(scale) && scale >= 0.0;
}
std::size_t index(int axis) {
  return static_cast<std::size_t>(axis);
}
std::uint32_t bit(int button) {
  return 1U << static_cast<unsigned>(button);
}
}  // namespace

Expected<void> TeleopMapping::validate() const {
  const std::string range = std::to_string(kJoystickAxes);
  if (!axisOk(axis_linear)) return makeError("teleop: axis_linear must be 0.." + range + "-1");
  if (!axisOk(axis_angular)) return makeError("teleop: axis_angular must be 0.." + range + "-1");
  if (axis_linear == axis_angular) return makeError("teleop: axis_linear and axis_angular are the same axis");
  if (!scaleOk(scale_linear) || !scaleOk(scale_angular) || !scaleOk(scale_linear_turbo) ||
      !scaleOk(scale_angular_turbo))
    return makeError("teleop: scales must be finite and >= 0");
  if (!buttonOk(enable_button))
    return makeError("teleop: enable_button must be 0..31 (the deadman is required)");
  if (enable_turbo_button != -1 && !buttonOk(enable_turbo_button))
    return makeError("teleop: enable_turbo_button must be -1 (none) or 0..31");
  if (enable_turbo_button == enable_button)
    return makeError("teleop: enable_turbo_button must differ from enable_button");
  if (!(deadzone >= 0.0 && deadzone < 1.0)) return makeError("teleop: deadzone must be in [0, 1)");
  return {};
}

double TeleopMapping::applyDeadzone(double axis) const {
  const double a = std::clamp(axis, -1.0, 1.0);
  const double magnitude = std::abs(a);
  if (!(magnitude > deadzone)) return 0.0;  // NaN reads as centred too
  return std::copysign((magnitude - deadzone) / (1.0 - deadzone), a);
}

double TeleopMapping::removeDeadzone(double value) const {
  const double v = std::clamp(value, -1.0, 1.0);
  if (v == 0.0) return 0.0;
  return std::copysign(deadzone + std::abs(v) * (1.0 - deadzone), v);
}

TeleopCommand TeleopMapping::map(const JoystickState& state) const {
  TeleopCommand command;
  command.stamp_ns = state.stamp_ns;
  if (!state.connected || !buttonHeld(state, enable_button) || !axisOk(axis_linear) || !axisOk(axis_angular))
    return command;  // zero, not enabled
  const bool turbo = buttonHeld(state, enable_turbo_button);
  command.enabled = true;
  command.linear_mps =
      (turbo ? scale_linear_turbo : scale_linear) * applyDeadzone(state.axes[index(axis_linear)]);
  command.angular_radps =
      (turbo ? scale_angular_turbo : scale_angular) * applyDeadzone(state.axes[index(axis_angular)]);
  return command;
}

void TeleopMapping::express(double linear_mps, double angular_radps, bool turbo, JoystickState& state) const {
  if (!axisOk(axis_linear) || !axisOk(axis_angular) || !buttonOk(enable_button)) return;
  const bool use_turbo = turbo && buttonOk(enable_turbo_button);
  const double lin_scale = use_turbo ? scale_linear_turbo : scale_linear;
  const double ang_scale = use_turbo ? scale_angular_turbo : scale_angular;
  const double lin = lin_scale > 0.0 ? linear_mps / lin_scale : 0.0;
  const double ang = ang_scale > 0.0 ? angular_radps / ang_scale : 0.0;
  state.axes[index(axis_linear)] = static_cast<float>(removeDeadzone(lin));
  state.axes[index(axis_angular)] = static_cast<float>(removeDeadzone(ang));
  state.buttons |= bit(enable_button);
  if (buttonOk(enable_turbo_button)) {
    if (use_turbo)
      state.buttons |= bit(enable_turbo_button);
    else
      state.buttons &= ~bit(enable_turbo_button);
  }
}

}  // namespace vigil::drivers
