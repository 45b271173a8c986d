// libFuzzer target: arbitrary bytes as a sequence of struct input_event
// into the evdev state machine (protocols.md §4), with SYN_DROPPED
// resynchronisation fed from the input too. No crash, no sanitizer report,
// every axis within -1..1, only mapped buttons set.
#include <linux/input.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>

#include "vigil/drivers/hw/evdev_joystick.hpp"

namespace hw = vigil::drivers::hw;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  hw::EvdevStateMachine machine;
  // Ranges from the first bytes (degenerate ones included).
  hw::EvdevAxisRanges ranges{};
  std::size_t at = 0;
  for (auto& range : ranges) {
    if (at + 9 > size) break;
    range.present = (data[at] & 1U) != 0;
    std::int16_t minimum = 0;
    std::int16_t maximum = 0;
    std::int32_t flat = 0;
    std::memcpy(&minimum, data + at + 1, 2);
    std::memcpy(&maximum, data + at + 3, 2);
    std::memcpy(&flat, data + at + 5, 4);
    range.minimum = minimum;
    range.maximum = maximum;
    range.flat = flat;
    at += 9;
  }
  machine.setRanges(ranges);
  machine.setConnected(true, 0);
  std::int64_t now = 0;
  const std::uint32_t mapped = (1U << hw::kEvdevButtonCodes.size()) - 1U;
  for (; at + sizeof(input_event) <= size; at += sizeof(input_event)) {
    input_event event;
    std::memcpy(&event, data + at, sizeof(event));
    now += 1000;
    if (machine.feed(event, now) == hw::EvdevStateMachine::Result::kResyncNeeded) {
      std::array<std::int32_t, vigil::drivers::kJoystickAxes> raw{};
      for (std::size_t i = 0; i < raw.size(); ++i)
        raw[i] =
            static_cast<std::int32_t>(static_cast<std::uint32_t>(event.value) * (i + 1));  // wraps, defined
      std::array<std::uint8_t, (KEY_MAX + 8) / 8> keys{};
      std::memcpy(keys.data(), data + at, std::min(keys.size(), sizeof(event)));
      keys[BTN_SOUTH / 8] = static_cast<std::uint8_t>(event.code);
      machine.resync(raw, keys, now);
    }
    const auto& state = machine.state();
    for (float axis : state.axes) {
      if (!std::isfinite(axis) || axis < -1.0F || axis > 1.0F) std::abort();
    }
    if ((state.buttons & ~mapped) != 0) std::abort();
  }
  return 0;
}
