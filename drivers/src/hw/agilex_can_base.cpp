#include "vigil/drivers/hw/agilex_can_base.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>

namespace vigil::drivers::hw {

namespace {
constexpr std::array<canid_t, 3> kReadIds = {agilex::kIdSystemState, agilex::kIdMotionState,
                                             agilex::kIdOdometry};
constexpr const char* kDevice = "agilex";
}  // namespace

AgilexCanBase::AgilexCanBase(AgilexCanConfig config, const rtos::Clock& clock)
    : config_(std::move(config)), clock_(clock), protocol_(config_) {}

AgilexCanBase::~AgilexCanBase() {
  // Leave the base stopped: one zero command (its own 500 ms timeout would
  // stop it anyway, this is sooner).
  if (active_.load() && socket_.isOpen()) (void)socket_.write(agilex::encodeMotionCommand(0.0, 0.0));
}

Expected<void> AgilexCanBase::configure() {
  if (auto ok = lifecycle_.checkConfigure(kDevice); !ok) return ok;
  if (auto ok = config_.validate(); !ok) return ok;
  if (auto ok = socket_.open(kDevice, config_.interface, kReadIds, /*error_frames=*/true); !ok) return ok;
  const std::int64_t now = clock_.now();
  protocol_.reset(now);
  // Control-mode enable (§2: standby accepts only 0x421). A full queue is
  // not an error: service() repeats it until 0x211 shows CAN mode.
  const CanSocket::Io io = socket_.write(agilex::encodeControlMode(agilex::ControlMode::kCan));
  if (io == CanSocket::Io::kDown || io == CanSocket::Io::kError) {
    const int error = socket_.lastErrno();
    socket_.close();
    return makeError(std::string(kDevice) + " " + config_.interface +
                     ": configure: send 0x421: " + std::strerror(error));
  }
  protocol_.onTransmitted(io == CanSocket::Io::kOk);
  last_published_stamp_ns_ = -1;
  for (auto& count : send_failures_) count.store(0);
  publish();
  lifecycle_.commit(LifecycleState::kInactive);
  state_.store(LifecycleState::kInactive, std::memory_order_release);
  return {};
}

Expected<void> AgilexCanBase::activate() {
  if (auto ok = lifecycle_.checkActivate(kDevice); !ok) return ok;
  active_.store(true, std::memory_order_release);
  lifecycle_.commit(LifecycleState::kActive);
  state_.store(LifecycleState::kActive, std::memory_order_release);
  return {};
}

Expected<void> AgilexCanBase::deactivate() {
  if (auto ok = lifecycle_.checkDeactivate(kDevice); !ok) return ok;
  active_.store(false, std::memory_order_release);
  // Stop now rather than at the base's timeout; best effort (the io task
  // stops sending 0x111 at its next service() anyway).
  if (socket_.isOpen()) (void)socket_.write(agilex::encodeMotionCommand(0.0, 0.0));
  lifecycle_.commit(LifecycleState::kInactive);
  state_.store(LifecycleState::kInactive, std::memory_order_release);
  return {};
}

bool AgilexCanBase::send(const BaseCommand& command) {
  if (!active_.load(std::memory_order_acquire) || !std::isfinite(command.linear_mps) ||
      !std::isfinite(command.angular_radps)) {
    countSend(BaseFailure::kCommandRejected);
    return false;
  }
  if (clock_.now() - command.stamp_ns > config_.command_timeout_ns) {
    countSend(BaseFailure::kStaleCommand);
    return false;
  }
  command_.store(command);  // service() sends the newest at the next 20 ms slot
  return true;
}

void AgilexCanBase::service(std::int64_t now_ns) {
  if (state_.load(std::memory_order_acquire) == LifecycleState::kUnconfigured) return;
  if (!socket_.isOpen() && now_ns >= reopen_at_ns_) {
    // The interface went away or down (read error): try again once a second.
    if (!socket_.open(kDevice, config_.interface, kReadIds, /*error_frames=*/true)) {
      reopen_at_ns_ = now_ns + kReopenPeriodNs;
    }
  }
  if (socket_.isOpen()) {
    can_frame frame{};
    for (int i = 0; i < kMaxFramesPerService; ++i) {
      const CanSocket::Io io = socket_.read(frame);
      if (io == CanSocket::Io::kOk) {
        protocol_.onFrame(frame, now_ns);
        continue;
      }
      if (io == CanSocket::Io::kWouldBlock) break;
      last_errno_.store(socket_.lastErrno(), std::memory_order_relaxed);
      if (socket_.lastErrno() == EPROTO) {  // not a classic CAN frame
        protocol_.count(BaseFailure::kProtocolError);
        continue;
      }
      // ENETDOWN once after `ip link set down`, ENODEV when the interface
      // is gone: reopen (the link timeout reports the silence meanwhile).
      socket_.close();
      reopen_at_ns_ = now_ns + kReopenPeriodNs;
      break;
    }
  }
  BaseCommand command{};
  const bool have = command_.load(command);
  const bool fresh = have && now_ns - command.stamp_ns <= config_.command_timeout_ns;
  can_frame out{};
  if (protocol_.due(now_ns, active_.load(std::memory_order_acquire), command, fresh, out)) {
    // ENOBUFS / EAGAIN: dropped and counted (kQueueFull), never waited for (§5).
    const CanSocket::Io io = socket_.isOpen() ? socket_.write(out) : CanSocket::Io::kDown;
    if (io != CanSocket::Io::kOk) last_errno_.store(socket_.lastErrno(), std::memory_order_relaxed);
    protocol_.onTransmitted(io == CanSocket::Io::kOk);
  }
  publish();
}

bool AgilexCanBase::latestOdometry(BaseOdometry& odometry) const {
  return odometry_.load(odometry);
}

BaseHealth AgilexCanBase::health() const {
  BaseHealth health;
  (void)health_.load(health);
  for (std::size_t i = 0; i < kBaseFailureKinds; ++i) {
    health.failures[i] += send_failures_[i].load(std::memory_order_relaxed);
  }
  return health;
}

AgilexStatus AgilexCanBase::status() const {
  AgilexStatus status;
  (void)status_.load(status);
  return status;
}

void AgilexCanBase::publish() {
  if (protocol_.hasOdometry() && protocol_.odometry().stamp_ns != last_published_stamp_ns_) {
    odometry_.store(protocol_.odometry());
    last_published_stamp_ns_ = protocol_.odometry().stamp_ns;
  }
  health_.store(protocol_.health());
  status_.store(protocol_.status());
}

}  // namespace vigil::drivers::hw
