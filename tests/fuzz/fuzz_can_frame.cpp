// libFuzzer target: arbitrary bytes as a sequence of struct can_frame (and
// a time step between frames) into the AgileX protocol state — frame
// parsing, odometry integration, the bus-off / link-timeout machine and the
// transmit scheduling (protocols.md §2, §5). No crash, no sanitizer report,
// and the odometry stays finite whatever arrives.
#include <linux/can.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>

#include "vigil/drivers/hw/agilex_protocol.hpp"

namespace hw = vigil::drivers::hw;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const hw::AgilexCanConfig config;
  hw::AgilexProtocolState state(config);
  state.reset(0);
  std::int64_t now = 0;
  // Each record: one byte of time step (ms) and flags, then a can_frame.
  constexpr std::size_t kRecord = 1 + sizeof(can_frame);
  for (std::size_t at = 0; at + kRecord <= size; at += kRecord) {
    const std::uint8_t control = data[at];
    can_frame frame;
    std::memcpy(&frame, data + at + 1, sizeof(frame));
    now += static_cast<std::int64_t>(control & 0x7FU) * 1'000'000;
    state.onFrame(frame, now);
    vigil::drivers::BaseCommand command{now, (control & 0x80U) ? 0.5 : -0.25, 0.1};
    can_frame out{};
    if (state.due(now, (control & 0x01U) != 0, command, (control & 0x02U) != 0, out)) {
      state.onTransmitted((control & 0x04U) == 0);
      if (out.len > CAN_MAX_DLEN) std::abort();
    }
    const auto& odometry = state.odometry();
    if (!std::isfinite(odometry.x_m) || !std::isfinite(odometry.y_m) ||
        !std::isfinite(odometry.heading_rad) || odometry.distance_m < 0.0) {
      std::abort();
    }
  }
  return 0;
}
