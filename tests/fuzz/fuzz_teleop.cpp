// libFuzzer target: the teleop mapping (drivers/include/vigil/drivers/joystick.hpp)
// under arbitrary mappings, pad states and wishes. The bytes are read as a
// fixed little-endian layout (missing bytes read as zero) so that seeds can be
// written by hand (the seeds in tests/fuzz/corpus/teleop/ are Python
// struct.pack('<4b5dq8fIB2dB', ...) of the fields below):
//   mapping: int8 axis_linear, axis_angular, enable_button, enable_turbo_button;
//            float64 scale_linear, scale_angular, scale_linear_turbo,
//            scale_angular_turbo, deadzone
//   state:   int64 stamp_ns; float32 axes[8]; uint32 buttons; uint8 connected
//   wish:    float64 linear, angular; uint8 turbo
// Mappings that validate() rejects are skipped (configure refuses them). For
// the rest, the invariants the gamepad driver and the safety case rely on:
//   map(): finite outputs; the stamp carried; enabled exactly when connected
//     and the deadman is held; not enabled => zero command; |linear| and
//     |angular| within the selected (normal or turbo) scale.
//   express() then map(): the wish back, clamped to full stick, to float
//     precision (the axes are float), with the deadman held.
// A violation aborts (__builtin_trap), which libFuzzer reports as a crash.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "vigil/drivers/joystick.hpp"

namespace {

class Reader {
 public:
  Reader(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  template <typename T>
  T take() {
    T value{};
    unsigned char bytes[sizeof(T)] = {};
    const std::size_t n = pos_ < size_ ? std::min(sizeof(T), size_ - pos_) : 0;
    if (n > 0) std::memcpy(bytes, data_ + pos_, n);
    pos_ += sizeof(T);
    std::memcpy(&value, bytes, sizeof(T));
    return value;
  }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
};

void check(bool ok) {
  if (!ok) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using vigil::drivers::JoystickState;
  using vigil::drivers::TeleopMapping;
  Reader in(data, size);

  TeleopMapping mapping;
  mapping.axis_linear = in.take<std::int8_t>();
  mapping.axis_angular = in.take<std::int8_t>();
  mapping.enable_button = in.take<std::int8_t>();
  mapping.enable_turbo_button = in.take<std::int8_t>();
  mapping.scale_linear = in.take<double>();
  mapping.scale_angular = in.take<double>();
  mapping.scale_linear_turbo = in.take<double>();
  mapping.scale_angular_turbo = in.take<double>();
  mapping.deadzone = in.take<double>();

  JoystickState state;
  state.stamp_ns = in.take<std::int64_t>();
  for (auto& axis : state.axes) axis = in.take<float>();
  state.buttons = in.take<std::uint32_t>();
  state.connected = (in.take<std::uint8_t>() & 1U) != 0;
  const double wish_linear = in.take<double>();
  const double wish_angular = in.take<double>();
  const bool wish_turbo = (in.take<std::uint8_t>() & 1U) != 0;

  if (!mapping.validate()) return -1;  // rejected at configure: not kept in the corpus

  // map() on the raw state.
  const auto command = mapping.map(state);
  const bool deadman = vigil::drivers::buttonHeld(state, mapping.enable_button);
  const bool turbo = vigil::drivers::buttonHeld(state, mapping.enable_turbo_button);
  check(std::isfinite(command.linear_mps) && std::isfinite(command.angular_radps));
  check(command.stamp_ns == state.stamp_ns);
  check(command.enabled == (state.connected && deadman));
  if (!command.enabled) check(command.linear_mps == 0.0 && command.angular_radps == 0.0);
  const double lin_scale = turbo ? mapping.scale_linear_turbo : mapping.scale_linear;
  const double ang_scale = turbo ? mapping.scale_angular_turbo : mapping.scale_angular;
  check(std::abs(command.linear_mps) <= lin_scale);
  check(std::abs(command.angular_radps) <= ang_scale);

  // express() then map(): the wish, clamped to full stick.
  if (!std::isfinite(wish_linear) || !std::isfinite(wish_angular)) return 0;
  JoystickState scripted = state;
  scripted.connected = true;
  mapping.express(wish_linear, wish_angular, wish_turbo, scripted);
  const auto back = mapping.map(scripted);
  check(back.enabled);
  const bool use_turbo = wish_turbo && mapping.enable_turbo_button != -1;
  const double s_lin = use_turbo ? mapping.scale_linear_turbo : mapping.scale_linear;
  const double s_ang = use_turbo ? mapping.scale_angular_turbo : mapping.scale_angular;
  // The axes are float: 2^-24 relative, amplified by the deadzone's rescale
  // (1 / (1 - deadzone)), times the scale; a little slack for the doubles.
  const double rel = 4.0 * 0x1p-24 / (1.0 - mapping.deadzone) + 1e-12;
  const double want_lin = std::clamp(wish_linear, -s_lin, s_lin);
  const double want_ang = std::clamp(wish_angular, -s_ang, s_ang);
  check(std::abs(back.linear_mps - want_lin) <= rel * s_lin);
  check(std::abs(back.angular_radps - want_ang) <= rel * s_ang);
  return 0;
}
