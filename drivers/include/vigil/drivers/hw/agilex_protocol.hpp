#pragma once
// AgileX CAN protocol v2 (Scout, Tracer, Hunter, Ranger): the frames as pure
// encode/decode functions, and the driver's protocol state (control-mode
// handshake, 50 Hz commanding, 0x211/0x221/0x311 parsing, odometry
// integration, bus-off and link-timeout handling) as a class without I/O, so
// that the host unit tests and the fuzzer drive it with synthetic frames.
// Facts: ../shared/docs/protocols.md §2 (AgileX) and §5 (SocketCAN).
#include <linux/can.h>

#include <array>
#include <cstdint>
#include <string>

#include "vigil/drivers/base.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::drivers::hw {

namespace agilex {

// protocols.md §2: standard 11-bit IDs.
constexpr canid_t kIdMotionCommand = 0x111;
constexpr canid_t kIdLights = 0x121;
constexpr canid_t kIdSystemState = 0x211;
constexpr canid_t kIdMotionState = 0x221;
constexpr canid_t kIdOdometry = 0x311;
constexpr canid_t kIdControlMode = 0x421;
constexpr canid_t kIdClearErrors = 0x441;

enum class ControlMode : std::uint8_t { kStandby = 0, kCan = 1, kUart = 2, kRemote = 3 };
enum class VehicleState : std::uint8_t { kNormal = 0, kEstop = 1, kError = 2 };

// 0x211 byte 4.
constexpr std::uint8_t kFaultUndervoltage = 0x01;
constexpr std::uint8_t kFaultLowVoltageWarning = 0x02;
constexpr std::uint8_t kFaultRemoteLost = 0x04;

struct SystemState {
  std::uint8_t vehicle_state = 0;  // VehicleState (raw: a future value stays visible)
  std::uint8_t control_mode = 0;   // ControlMode (raw)
  double battery_v = 0.0;
  std::uint8_t fault_bits = 0;
  std::uint8_t counter = 0;
};

struct MotionState {
  double linear_mps = 0.0;
  double angular_radps = 0.0;
};

struct OdometryCounts {
  std::int32_t left_mm = 0;
  std::int32_t right_mm = 0;
};

// 0x111 (and 0x221, same layout): int16 mm/s, int16 0.001 rad/s, big-endian,
// bytes 4..7 zero. Values are rounded and saturated to int16.
// encodeMotion(0.15, 0) = 00 96 00 00 00 00 00 00 (the doc's example).
can_frame encodeMotion(canid_t id, double linear_mps, double angular_radps);
inline can_frame encodeMotionCommand(double linear_mps, double angular_radps) {
  return encodeMotion(kIdMotionCommand, linear_mps, angular_radps);
}
can_frame encodeControlMode(ControlMode mode);
can_frame encodeSystemState(const SystemState& state);
can_frame encodeOdometry(const OdometryCounts& counts);

// False when the frame is too short for the fields (protocol error); the ID
// is not checked (the caller dispatches on it).
bool decodeMotion(const can_frame& frame, MotionState& out);
bool decodeSystemState(const can_frame& frame, SystemState& out);
bool decodeOdometry(const can_frame& frame, OdometryCounts& out);
bool decodeControlMode(const can_frame& frame, ControlMode& out);

// Wrap-safe difference of two int32 wheel counters: the base's counters
// wrap at ±2^31 mm, and a + (b - a) must hold across the wrap.
constexpr std::int32_t counterDelta(std::int32_t from, std::int32_t to) {
  return static_cast<std::int32_t>(static_cast<std::uint32_t>(to) - static_cast<std::uint32_t>(from));
}

const char* toString(ControlMode mode);

}  // namespace agilex

struct AgilexCanConfig {
  std::string interface = "can0";  // SocketCAN interface (vcan0 in the kernel tests)
  double track_width_m = 0.582;    // left-right wheel distance used to integrate 0x311
  double max_linear_mps = 1.5;     // commands beyond are clamped (BaseDriver::send)
  double max_angular_radps = 2.0;
  std::int64_t command_period_ns = 20'000'000;     // 0x111 at 50 Hz (§2)
  std::int64_t command_timeout_ns = 500'000'000;   // our watchdog, as the base's own (§2)
  std::int64_t link_timeout_ns = 500'000'000;      // no 0x211 nor 0x311 for this long: kLinkTimeout
  std::int64_t enable_retry_ns = 100'000'000;      // re-send 0x421 until 0x211 shows CAN mode
  std::int64_t enable_timeout_ns = 2'000'000'000;  // no CAN mode after this: kFailed (keeps trying)

  Expected<void> validate() const;
};

// What the driver knows about the link beyond BaseOdometry.
struct AgilexStatus {
  bool can_mode = false;       // the last 0x211 said CAN mode
  bool bus_off = false;        // controller bus-off: not commanding
  bool link_timeout = false;   // no 0x211/0x311 within link_timeout_ns
  bool enable_failed = false;  // no CAN mode within enable_timeout_ns of configure
  bool error_passive = false;  // controller error-warning/passive (CAN_ERR_CRTL)
  agilex::SystemState system{};
  bool system_seen = false;
  std::uint32_t frames_rx = 0;
  std::uint32_t frames_tx = 0;
  std::uint32_t error_frames = 0;
  std::uint32_t bus_off_events = 0;
  std::uint32_t bus_recoveries = 0;
  std::uint32_t ignored_frames = 0;  // IDs we do not read, RTR, extended
};
static_assert(std::is_trivially_copyable_v<AgilexStatus>);

// The protocol state of the driver: fed with every frame read (data or
// error) and asked what to transmit. No I/O, no clock of its own, no heap.
class AgilexProtocolState {
 public:
  explicit AgilexProtocolState(const AgilexCanConfig& config) : config_(config) {}

  // configure(): forget everything, odometry back to 0,0,0; the control-mode
  // handshake starts at `now_ns`.
  void reset(std::int64_t now_ns);

  // One frame as read from a CAN_RAW socket (data or error frame).
  void onFrame(const can_frame& frame, std::int64_t now_ns);

  // The frame to transmit now, if any: 0x421 while the base is not in CAN
  // mode (every enable_retry_ns), else 0x111 every command_period_ns while
  // `commanding` (ACTIVE) — the newest command when it is fresh
  // (`command_fresh`), zero otherwise. Nothing at all while bus-off. Also
  // runs the link-timeout and enable-timeout checks.
  bool due(std::int64_t now_ns, bool commanding, const BaseCommand& command, bool command_fresh,
           can_frame& out);

  // The result of transmitting what due() returned: false = dropped
  // (ENOBUFS/EAGAIN: counted as kQueueFull, nothing is retried — the next
  // period sends a newer command).
  void onTransmitted(bool queued);

  void count(BaseFailure kind) { ++failures_[static_cast<std::size_t>(kind)]; }

  bool hasOdometry() const { return odometry_seen_; }
  const BaseOdometry& odometry() const { return odometry_; }
  const AgilexStatus& status() const { return status_; }
  BaseHealth health() const;
  // Whether the motors move on commands: CAN mode, no e-stop, bus on.
  bool motorsEnabled() const;
  void setCommanding(bool commanding) { commanding_ = commanding; }

 private:
  void onError(const can_frame& frame);
  void onSystemState(const agilex::SystemState& state, std::int64_t now_ns);
  void onOdometry(const agilex::OdometryCounts& counts, std::int64_t now_ns);
  void busReturned();

  AgilexCanConfig config_;
  AgilexStatus status_{};
  BaseOdometry odometry_{};
  bool odometry_seen_ = false;
  agilex::OdometryCounts last_counts_{};
  bool counts_seen_ = false;
  agilex::MotionState measured_{};
  std::array<std::uint32_t, kBaseFailureKinds> failures_{};
  std::int64_t configured_ns_ = 0;
  std::int64_t last_report_ns_ = 0;  // newest 0x211 or 0x311
  std::int64_t next_enable_ns_ = 0;
  std::int64_t next_command_ns_ = 0;
  bool watchdog_stopped_ = false;
  bool commanding_ = false;
  bool estop_ = false;
  bool error_state_ = false;
};

}  // namespace vigil::drivers::hw
