#pragma once
// The AgileX base (Scout, Tracer, Hunter, Ranger) over SocketCAN, CAN
// protocol v2 (protocols.md §2, §5), and a simulated base for the other end
// of the bus.
//
// Threads: send(), latestOdometry(), health() and status() are for the
// control / safety tasks; they never block and never allocate (seqlock
// cells and atomics). service(now_ns) is for the io task: it reads every
// pending frame (non-blocking), runs the protocol (AgilexProtocolState) and
// transmits what is due (0x421 during the handshake, 0x111 at 50 Hz when
// ACTIVE). configure() must not run concurrently with service();
// activate() and deactivate() may.
//
// Handshake: configure() opens the interface and sends 0x421 = CAN; it does
// not wait. service() repeats 0x421 until 0x211 shows CAN mode (health
// kDegraded meanwhile, kFailed after enable_timeout_ns). activate() is
// allowed before the base is in CAN mode: commands flow once it is.
#include <array>
#include <atomic>
#include <cstdint>
#include <span>
#include <string>

#include "vigil/drivers/base.hpp"
#include "vigil/drivers/hw/agilex_protocol.hpp"
#include "vigil/drivers/hw/can_seqlock.hpp"
#include "vigil/drivers/hw/can_socket.hpp"
#include "vigil/drivers/lifecycle.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers::hw {

class AgilexCanBase final : public BaseDriver {
 public:
  // `clock` stamps nothing: it only judges the age of a command in send().
  AgilexCanBase(AgilexCanConfig config, const rtos::Clock& clock);
  ~AgilexCanBase() override;

  Expected<void> configure() override;
  Expected<void> activate() override;
  Expected<void> deactivate() override;
  LifecycleState state() const override { return state_.load(std::memory_order_acquire); }

  bool send(const BaseCommand& command) override;
  bool latestOdometry(BaseOdometry& odometry) const override;
  BaseHealth health() const override;
  std::int64_t commandTimeoutNs() const override { return config_.command_timeout_ns; }

  // The io task's periodic call (every 10 ms or faster keeps the 50 Hz grid).
  void service(std::int64_t now_ns) override;
  AgilexStatus status() const;
  // errno of the last failed write or read (0: none): for the report line.
  int lastErrno() const { return last_errno_.load(std::memory_order_relaxed); }

  static constexpr std::int64_t kReopenPeriodNs = 1'000'000'000;
  static constexpr int kMaxFramesPerService = 64;

 private:
  void publish();
  void countSend(BaseFailure kind) {
    send_failures_[static_cast<std::size_t>(kind)].fetch_add(1, std::memory_order_relaxed);
  }

  AgilexCanConfig config_;
  const rtos::Clock& clock_;
  CanSocket socket_;
  AgilexProtocolState protocol_;
  Lifecycle lifecycle_;
  std::atomic<LifecycleState> state_{LifecycleState::kUnconfigured};
  std::atomic<bool> active_{false};
  std::int64_t reopen_at_ns_ = 0;
  std::int64_t last_published_stamp_ns_ = -1;

  SeqlockCell<BaseCommand> command_;
  SeqlockCell<BaseOdometry> odometry_;
  SeqlockCell<BaseHealth> health_;
  SeqlockCell<AgilexStatus> status_;
  std::array<std::atomic<std::uint32_t>, kBaseFailureKinds> send_failures_{};
  std::atomic<int> last_errno_{0};
};

struct SimAgilexParams {
  std::string interface = "vcan0";
  double track_width_m = 0.582;
  std::int64_t command_timeout_ns = 500'000'000;  // the base's own (§2): no 0x111 → speed 0
  std::int64_t state_period_ns = 100'000'000;     // 0x211
  std::int64_t motion_period_ns = 20'000'000;     // 0x221 and 0x311
  double battery_v = 25.2;
  std::int32_t initial_left_mm = 0;  // start the counters anywhere (near the int32 wrap, say)
  std::int32_t initial_right_mm = 0;
};

// The base's side of the bus: standby until 0x421 = 1, then it integrates
// 0x111 commands (speed 0 after its command timeout, on e-stop and on an
// error) and reports 0x211 / 0x221 / 0x311 at their periods. The model
// (receive / emit) is pure; open() + service() put it on a CAN_RAW socket.
class SimAgilexBase {
 public:
  explicit SimAgilexBase(SimAgilexParams params = {});

  Expected<void> open();  // its own CAN_RAW socket on params.interface
  void close() { socket_.close(); }
  // Reads every pending frame, advances the model to now_ns, sends what is due.
  void service(std::int64_t now_ns);

  // The model.
  void receive(const can_frame& frame, std::int64_t now_ns);
  // Frames due at now_ns (at most out.size()); advances the wheels first.
  std::size_t emit(std::int64_t now_ns, std::span<can_frame> out);

  // Fault injection.
  void setEstop(bool pressed) { estop_ = pressed; }
  void setError(bool error) { error_ = error; }
  void setFaultBits(std::uint8_t bits) { fault_bits_ = bits; }
  void setSilent(bool silent) { silent_ = silent; }  // stops emitting (the base's CAN cable cut)
  void setMode(agilex::ControlMode mode) { mode_ = mode; }

  agilex::ControlMode mode() const { return mode_; }
  double appliedLinearMps() const { return applied_linear_; }
  double appliedAngularRadps() const { return applied_angular_; }
  double leftMm() const { return left_mm_; }  // cumulative since construction
  double rightMm() const { return right_mm_; }
  double trueX() const { return x_; }
  double trueY() const { return y_; }
  double trueHeading() const { return heading_; }
  std::uint32_t commandsReceived() const { return commands_; }
  std::uint32_t framesSent() const { return sent_; }
  std::uint32_t framesDropped() const { return dropped_; }

 private:
  void advance(std::int64_t now_ns);
  std::int32_t counter(double initial, double travelled) const;

  SimAgilexParams params_;
  CanSocket socket_;
  agilex::ControlMode mode_ = agilex::ControlMode::kStandby;
  bool estop_ = false;
  bool error_ = false;
  bool silent_ = false;
  std::uint8_t fault_bits_ = 0;
  std::uint8_t counter_ = 0;
  bool started_ = false;
  std::int64_t last_ns_ = 0;
  std::int64_t next_state_ns_ = 0;
  std::int64_t next_motion_ns_ = 0;
  std::int64_t last_command_ns_ = 0;
  bool command_seen_ = false;
  double commanded_linear_ = 0.0;
  double commanded_angular_ = 0.0;
  double applied_linear_ = 0.0;
  double applied_angular_ = 0.0;
  double left_mm_ = 0.0;
  double right_mm_ = 0.0;
  double x_ = 0.0;
  double y_ = 0.0;
  double heading_ = 0.0;
  std::uint32_t commands_ = 0;
  std::uint32_t sent_ = 0;
  std::uint32_t dropped_ = 0;
};

}  // namespace vigil::drivers::hw
