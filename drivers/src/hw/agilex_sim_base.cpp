// The simulated AgileX base: the robot's side of protocol v2 (protocols.md
// §2) for the kernel tests on vcan0 and for host tests of the protocol.
#include <array>
#include <cmath>

#include "vigil/drivers/hw/agilex_can_base.hpp"

namespace vigil::drivers::hw {

namespace {
constexpr std::array<canid_t, 3> kSimReadIds = {agilex::kIdControlMode, agilex::kIdMotionCommand,
                                                agilex::kIdClearErrors};
}

SimAgilexBase::SimAgilexBase(SimAgilexParams params) : params_(std::move(params)) {}

Expected<void> SimAgilexBase::open() {
  return socket_.open("sim-agilex", params_.interface, kSimReadIds, /*error_frames=*/false);
}

void SimAgilexBase::receive(const can_frame& frame, std::int64_t now_ns) {
  if ((frame.can_id & (CAN_ERR_FLAG | CAN_EFF_FLAG | CAN_RTR_FLAG)) != 0) return;
  switch (frame.can_id & CAN_SFF_MASK) {
    case agilex::kIdControlMode: {
      agilex::ControlMode mode;
      if (agilex::decodeControlMode(frame, mode) && mode_ != agilex::ControlMode::kRemote) mode_ = mode;
      return;
    }
    case agilex::kIdMotionCommand: {
      // Standby accepts only 0x421 (§2).
      if (mode_ != agilex::ControlMode::kCan) return;
      agilex::MotionState command;
      if (!agilex::decodeMotion(frame, command)) return;
      advance(now_ns);
      commanded_linear_ = command.linear_mps;
      commanded_angular_ = command.angular_radps;
      last_command_ns_ = now_ns;
      command_seen_ = true;
      ++commands_;
      return;
    }
    case agilex::kIdClearErrors:
      error_ = false;
      fault_bits_ = 0;
      return;
    default:
      return;
  }
}

void SimAgilexBase::advance(std::int64_t now_ns) {
  if (!started_) {
    started_ = true;
    last_ns_ = now_ns;
    next_state_ns_ = now_ns;
    next_motion_ns_ = now_ns;
    return;
  }
  const double dt = static_cast<double>(now_ns - last_ns_) * 1e-9;
  if (dt <= 0.0) return;
  last_ns_ = now_ns;
  // The base's own command timeout: no 0x111 for 500 ms → speed 0 (§2).
  const bool driving = mode_ == agilex::ControlMode::kCan && !estop_ && !error_ && command_seen_ &&
                       now_ns - last_command_ns_ <= params_.command_timeout_ns;
  applied_linear_ = driving ? commanded_linear_ : 0.0;
  applied_angular_ = driving ? commanded_angular_ : 0.0;
  const double half_track = 0.5 * params_.track_width_m;
  const double left_m = (applied_linear_ - applied_angular_ * half_track) * dt;
  const double right_m = (applied_linear_ + applied_angular_ * half_track) * dt;
  left_mm_ += left_m * 1000.0;
  right_mm_ += right_m * 1000.0;
  const double ds = 0.5 * (left_m + right_m);
  const double dtheta = (right_m - left_m) / params_.track_width_m;
  x_ += ds * std::cos(heading_ + 0.5 * dtheta);
  y_ += ds * std::sin(heading_ + 0.5 * dtheta);
  heading_ += dtheta;
}

// The base's int32 counter: wraps at ±2^31 mm like the real one.
std::int32_t SimAgilexBase::counter(double initial, double travelled) const {
  const auto total = static_cast<std::int64_t>(std::llround(initial + travelled));
  return static_cast<std::int32_t>(
      static_cast<std::uint32_t>(static_cast<std::uint64_t>(total) & 0xFFFFFFFFU));
}

std::size_t SimAgilexBase::emit(std::int64_t now_ns, std::span<can_frame> out) {
  advance(now_ns);
  std::size_t n = 0;
  if (silent_) {
    next_state_ns_ = now_ns;
    next_motion_ns_ = now_ns;
    return 0;
  }
  if (now_ns >= next_state_ns_ && n < out.size()) {
    next_state_ns_ = now_ns + params_.state_period_ns;
    agilex::SystemState state;
    state.vehicle_state = static_cast<std::uint8_t>(
        estop_ ? agilex::VehicleState::kEstop
               : (error_ ? agilex::VehicleState::kError : agilex::VehicleState::kNormal));
    state.control_mode = static_cast<std::uint8_t>(mode_);
    state.battery_v = params_.battery_v;
    state.fault_bits = fault_bits_;
    state.counter = counter_++;
    out[n++] = agilex::encodeSystemState(state);
  }
  if (now_ns >= next_motion_ns_ && n + 2 <= out.size()) {
    next_motion_ns_ = now_ns + params_.motion_period_ns;
    out[n++] = agilex::encodeMotion(agilex::kIdMotionState, applied_linear_, applied_angular_);
    out[n++] = agilex::encodeOdometry(
        {counter(params_.initial_left_mm, left_mm_), counter(params_.initial_right_mm, right_mm_)});
  }
  return n;
}

void SimAgilexBase::service(std::int64_t now_ns) {
  if (!socket_.isOpen()) return;
  can_frame frame{};
  for (int i = 0; i < 64 && socket_.read(frame) == CanSocket::Io::kOk; ++i) receive(frame, now_ns);
  std::array<can_frame, 4> frames{};
  const std::size_t n = emit(now_ns, frames);
  for (std::size_t i = 0; i < n; ++i) {
    if (socket_.write(frames[i]) == CanSocket::Io::kOk) {
      ++sent_;
    } else {
      ++dropped_;
    }
  }
}

}  // namespace vigil::drivers::hw
