#include "vigil/drivers/hw/agilex_protocol.hpp"

#include <linux/can/error.h>
#include <net/if.h>

#include <algorithm>
#include <cmath>

namespace vigil::drivers::hw {

namespace agilex {

namespace {

std::int16_t saturate16(double value) {
  if (!std::isfinite(value)) return 0;
  const double rounded = std::round(value);
  return static_cast<std::int16_t>(std::clamp(rounded, -32768.0, 32767.0));
}

// Motorola (big-endian) byte order on every AgileX frame (§2).
void put16(can_frame& frame, std::size_t at, std::int16_t value) {
  const auto raw = static_cast<std::uint16_t>(value);
  frame.data[at] = static_cast<std::uint8_t>(raw >> 8U);
  frame.data[at + 1] = static_cast<std::uint8_t>(raw & 0xFFU);
}

void put32(can_frame& frame, std::size_t at, std::int32_t value) {
  const auto raw = static_cast<std::uint32_t>(value);
  for (std::size_t i = 0; i < 4; ++i) {
    frame.data[at + i] = static_cast<std::uint8_t>((raw >> (8U * (3U - i))) & 0xFFU);
  }
}

std::int16_t get16(const can_frame& frame, std::size_t at) {
  return static_cast<std::int16_t>(
      static_cast<std::uint16_t>((static_cast<unsigned>(frame.data[at]) << 8U) | frame.data[at + 1]));
}

std::int32_t get32(const can_frame& frame, std::size_t at) {
  std::uint32_t raw = 0;
  for (std::size_t i = 0; i < 4; ++i) raw = (raw << 8U) | frame.data[at + i];
  return static_cast<std::int32_t>(raw);
}

can_frame blank(canid_t id) {
  can_frame frame{};
  frame.can_id = id;
  frame.len = 8;  // the base sends and expects full 8-byte frames
  return frame;
}

}  // namespace

can_frame encodeMotion(canid_t id, double linear_mps, double angular_radps) {
  can_frame frame = blank(id);
  put16(frame, 0, saturate16(linear_mps * 1000.0));     // mm/s
  put16(frame, 2, saturate16(angular_radps * 1000.0));  // 0.001 rad/s
  return frame;
}

can_frame encodeControlMode(ControlMode mode) {
  can_frame frame = blank(kIdControlMode);
  frame.data[0] = static_cast<std::uint8_t>(mode);
  return frame;
}

can_frame encodeSystemState(const SystemState& state) {
  can_frame frame = blank(kIdSystemState);
  frame.data[0] = state.vehicle_state;
  frame.data[1] = state.control_mode;
  const double tenths = std::clamp(std::round(state.battery_v * 10.0), 0.0, 65535.0);
  const auto battery = static_cast<std::uint16_t>(tenths);
  frame.data[2] = static_cast<std::uint8_t>(battery >> 8U);
  frame.data[3] = static_cast<std::uint8_t>(battery & 0xFFU);
  frame.data[4] = state.fault_bits;
  frame.data[7] = state.counter;
  return frame;
}

can_frame encodeOdometry(const OdometryCounts& counts) {
  can_frame frame = blank(kIdOdometry);
  put32(frame, 0, counts.left_mm);
  put32(frame, 4, counts.right_mm);
  return frame;
}

bool decodeMotion(const can_frame& frame, MotionState& out) {
  if (frame.len < 4) return false;
  out.linear_mps = get16(frame, 0) / 1000.0;
  out.angular_radps = get16(frame, 2) / 1000.0;
  return true;
}

bool decodeSystemState(const can_frame& frame, SystemState& out) {
  if (frame.len < 5) return false;
  out.vehicle_state = frame.data[0];
  out.control_mode = frame.data[1];
  const auto battery =
      static_cast<std::uint16_t>((static_cast<unsigned>(frame.data[2]) << 8U) | frame.data[3]);
  out.battery_v = battery / 10.0;
  out.fault_bits = frame.data[4];
  out.counter = frame.len >= 8 ? frame.data[7] : 0;
  return true;
}

bool decodeOdometry(const can_frame& frame, OdometryCounts& out) {
  if (frame.len < 8) return false;
  out.left_mm = get32(frame, 0);
  out.right_mm = get32(frame, 4);
  return true;
}

bool decodeControlMode(const can_frame& frame, ControlMode& out) {
  if (frame.len < 1 || frame.data[0] > static_cast<std::uint8_t>(ControlMode::kRemote)) return false;
  out = static_cast<ControlMode>(frame.data[0]);
  return true;
}

const char* toString(ControlMode mode) {
  switch (mode) {
    case ControlMode::kStandby:
      return "standby";
    case ControlMode::kCan:
      return "can";
    case ControlMode::kUart:
      return "uart";
    case ControlMode::kRemote:
      return "remote";
  }
  return "?";
}

}  // namespace agilex

Expected<void> AgilexCanConfig::validate() const {
  if (interface.empty() || interface.size() >= IFNAMSIZ) {
    return makeError("agilex: interface '" + interface + "' must be 1.." + std::to_string(IFNAMSIZ - 1) +
                     " characters");
  }
  if (!std::isfinite(track_width_m) || track_width_m <= 0.0) {
    return makeError("agilex " + interface + ": track_width_m must be > 0");
  }
  if (!std::isfinite(max_linear_mps) || max_linear_mps <= 0.0 || !std::isfinite(max_angular_radps) ||
      max_angular_radps <= 0.0) {
    return makeError("agilex " + interface + ": max_linear_mps and max_angular_radps must be > 0");
  }
  if (command_period_ns <= 0 || command_timeout_ns <= 0 || link_timeout_ns <= 0 || enable_retry_ns <= 0 ||
      enable_timeout_ns <= 0) {
    return makeError("agilex " + interface + ": every period and timeout must be > 0");
  }
  return {};
}

void AgilexProtocolState::reset(std::int64_t now_ns) {
  const bool commanding = commanding_;
  *this = AgilexProtocolState(config_);
  commanding_ = commanding;
  configured_ns_ = now_ns;
  last_report_ns_ = now_ns;  // the link timeout counts from configure()
  next_enable_ns_ = now_ns;
  next_command_ns_ = now_ns;
  watchdog_stopped_ = true;  // nothing commanded yet: stopped, not a watchdog event
}

void AgilexProtocolState::onFrame(const can_frame& frame, std::int64_t now_ns) {
  if ((frame.can_id & CAN_ERR_FLAG) != 0) {
    onError(frame);
    return;
  }
  ++status_.frames_rx;
  // A controller that delivers frames again is back on the bus, whether or
  // not it told us with CAN_ERR_RESTARTED (§5).
  busReturned();
  if ((frame.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG)) != 0) {
    ++status_.ignored_frames;
    return;
  }
  switch (frame.can_id & CAN_SFF_MASK) {
    case agilex::kIdSystemState: {
      agilex::SystemState state;
      if (!agilex::decodeSystemState(frame, state)) {
        count(BaseFailure::kProtocolError);
        return;
      }
      onSystemState(state, now_ns);
      return;
    }
    case agilex::kIdMotionState: {
      if (!agilex::decodeMotion(frame, measured_)) count(BaseFailure::kProtocolError);
      return;
    }
    case agilex::kIdOdometry: {
      agilex::OdometryCounts counts;
      if (!agilex::decodeOdometry(frame, counts)) {
        count(BaseFailure::kProtocolError);
        return;
      }
      onOdometry(counts, now_ns);
      return;
    }
    default:
      ++status_.ignored_frames;
      return;
  }
}

// Error frames (§5): class bits in can_id, controller details in data[1].
void AgilexProtocolState::onError(const can_frame& frame) {
  ++status_.error_frames;
  if ((frame.can_id & CAN_ERR_BUSOFF) != 0 && !status_.bus_off) {
    status_.bus_off = true;
    ++status_.bus_off_events;
  }
  if ((frame.can_id & CAN_ERR_RESTARTED) != 0) busReturned();
  if ((frame.can_id & CAN_ERR_CRTL) != 0 && frame.len >= 2) {
    const std::uint8_t crtl = frame.data[1];
    if ((crtl & CAN_ERR_CRTL_ACTIVE) != 0) {
      status_.error_passive = false;
    } else if ((crtl & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING | CAN_ERR_CRTL_RX_PASSIVE |
                        CAN_ERR_CRTL_TX_PASSIVE)) != 0) {
      status_.error_passive = true;
    }
  }
}

void AgilexProtocolState::busReturned() {
  if (!status_.bus_off) return;
  status_.bus_off = false;
  ++status_.bus_recoveries;
}

void AgilexProtocolState::onSystemState(const agilex::SystemState& state, std::int64_t now_ns) {
  last_report_ns_ = now_ns;
  status_.link_timeout = false;
  status_.system = state;
  status_.system_seen = true;
  status_.can_mode = state.control_mode == static_cast<std::uint8_t>(agilex::ControlMode::kCan);
  if (status_.can_mode) status_.enable_failed = false;
  const bool estop = state.vehicle_state == static_cast<std::uint8_t>(agilex::VehicleState::kEstop);
  const bool error = state.vehicle_state == static_cast<std::uint8_t>(agilex::VehicleState::kError);
  if (estop && !estop_) count(BaseFailure::kEstop);  // counted on each press
  if (error && !error_state_) count(BaseFailure::kStall);
  estop_ = estop;
  error_state_ = error;
  odometry_.estop = estop_;
  odometry_.stalled = error_state_;
  odometry_.motors_enabled = motorsEnabled();
}

void AgilexProtocolState::onOdometry(const agilex::OdometryCounts& counts, std::int64_t now_ns) {
  const std::int64_t previous_ns = last_report_ns_;
  last_report_ns_ = now_ns;
  status_.link_timeout = false;
  if (counts_seen_) {
    const double left_m = agilex::counterDelta(last_counts_.left_mm, counts.left_mm) * 1e-3;
    const double right_m = agilex::counterDelta(last_counts_.right_mm, counts.right_mm) * 1e-3;
    // A jump no wheel can make since the last report (the base restarted
    // and its counters began again at 0): take the new counts as the
    // reference instead of teleporting the pose.
    const double elapsed_s = std::max(static_cast<double>(now_ns - previous_ns) * 1e-9, 0.1);
    const double plausible_m = 5.0 * elapsed_s;
    if (std::abs(left_m) > plausible_m || std::abs(right_m) > plausible_m) {
      count(BaseFailure::kProtocolError);
    } else {
      // Differential drive, midpoint heading for the chord.
      const double ds = 0.5 * (left_m + right_m);
      const double dtheta = (right_m - left_m) / config_.track_width_m;
      const double mid = odometry_.heading_rad + 0.5 * dtheta;
      odometry_.x_m += ds * std::cos(mid);
      odometry_.y_m += ds * std::sin(mid);
      odometry_.heading_rad += dtheta;
      odometry_.distance_m += std::abs(ds);
    }
  }
  last_counts_ = counts;
  counts_seen_ = true;
  odometry_.stamp_ns = now_ns;
  odometry_.linear_mps = measured_.linear_mps;
  odometry_.angular_radps = measured_.angular_radps;
  odometry_.motors_enabled = motorsEnabled();
  odometry_seen_ = true;
}

bool AgilexProtocolState::motorsEnabled() const {
  return commanding_ && status_.can_mode && !estop_ && !status_.bus_off && !status_.link_timeout;
}

bool AgilexProtocolState::due(std::int64_t now_ns, bool commanding, const BaseCommand& command,
                              bool command_fresh, can_frame& out) {
  if (commanding && !commanding_) watchdog_stopped_ = true;
  commanding_ = commanding;
  if (now_ns - last_report_ns_ > config_.link_timeout_ns && !status_.link_timeout) {
    status_.link_timeout = true;
    count(BaseFailure::kLinkTimeout);
  }
  if (!status_.can_mode && !status_.enable_failed && now_ns - configured_ns_ > config_.enable_timeout_ns) {
    status_.enable_failed = true;
  }
  odometry_.motors_enabled = motorsEnabled();
  // Bus-off: the controller cannot send; stop commanding until it is back (§5).
  if (status_.bus_off) return false;
  if (!status_.can_mode) {
    // Standby accepts only 0x421 (§2): ask again until 0x211 shows CAN mode.
    if (now_ns < next_enable_ns_) return false;
    next_enable_ns_ = now_ns + config_.enable_retry_ns;
    out = agilex::encodeControlMode(agilex::ControlMode::kCan);
    return true;
  }
  if (!commanding_ || now_ns < next_command_ns_) return false;
  // Keep the 50 Hz grid; after a gap (a late service call) start afresh.
  next_command_ns_ += config_.command_period_ns;
  if (next_command_ns_ <= now_ns) next_command_ns_ = now_ns + config_.command_period_ns;
  double linear = 0.0;
  double angular = 0.0;
  if (command_fresh) {
    watchdog_stopped_ = false;
    // Zero while e-stopped or silent, so that the base does not lurch with
    // an old set-point when it comes back.
    if (!estop_ && !status_.link_timeout) {
      linear = std::clamp(command.linear_mps, -config_.max_linear_mps, config_.max_linear_mps);
      angular = std::clamp(command.angular_radps, -config_.max_angular_radps, config_.max_angular_radps);
    }
  } else if (!watchdog_stopped_) {
    watchdog_stopped_ = true;
    count(BaseFailure::kWatchdogStop);
  }
  out = agilex::encodeMotionCommand(linear, angular);
  return true;
}

void AgilexProtocolState::onTransmitted(bool queued) {
  if (queued) {
    ++status_.frames_tx;
  } else {
    count(BaseFailure::kQueueFull);  // dropped, never retried: the next period has a newer command
  }
}

BaseHealth AgilexProtocolState::health() const {
  BaseHealth health;
  health.failures = failures_;
  if (status_.bus_off || status_.link_timeout || status_.enable_failed) {
    health.level = HealthLevel::kFailed;
  } else if (estop_ || error_state_ || status_.error_passive || !status_.can_mode ||
             (status_.system.fault_bits & (agilex::kFaultUndervoltage | agilex::kFaultRemoteLost)) != 0) {
    health.level = HealthLevel::kDegraded;
  } else {
    health.level = HealthLevel::kOk;
  }
  return health;
}

}  // namespace vigil::drivers::hw
