#pragma once
// Mobile base: one interface for the Pioneer ARCOS serial base, the AgileX
// CAN base and the simulated base. Messages are plain fixed-size structs with
// units in the names, stamped on the injected clock (rtos::Clock).
#include <array>
#include <cstdint>
#include <type_traits>

#include "vigil/drivers/lifecycle.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::drivers {

// Velocity set-point in the base frame (+x forward, +angular counter-clockwise).
// ARCOS takes VEL mm/s + RVEL deg/s, AgileX 0x111 mm/s + 0.001 rad/s: both fit.
struct BaseCommand {
  std::int64_t stamp_ns = 0;  // when the sender made it
  double linear_mps = 0.0;
  double angular_radps = 0.0;
};

// What the base reports about itself: pose integrated from its wheel
// encoders in its own odometry frame (starts at 0,0,0 on configure()).
struct BaseOdometry {
  std::int64_t stamp_ns = 0;  // sample time on the injected clock
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;  // counter-clockwise, unwrapped (no jump at ±pi)
  double linear_mps = 0.0;   // measured by the encoders
  double angular_radps = 0.0;
  double distance_m = 0.0;  // cumulative path length, never decreases
  bool motors_enabled = false;
  bool stalled = false;  // ARCOS STALL bits / AgileX motor fault
  bool estop = false;    // e-stop pressed: the base does not move whatever is sent
};
static_assert(std::is_trivially_copyable_v<BaseCommand> && std::is_standard_layout_v<BaseCommand>);
static_assert(std::is_trivially_copyable_v<BaseOdometry> && std::is_standard_layout_v<BaseOdometry>);

enum class HealthLevel : std::uint8_t { kOk, kDegraded, kFailed };

// Failure kinds a base counts (PX4-style: count each kind, a degraded device
// is a state, not a crash).
enum class BaseFailure : std::uint8_t {
  kCommandRejected,  // send() while not ACTIVE, or a non-finite command
  kQueueFull,        // the outgoing command could not be queued (CAN ENOBUFS, sim delay ring full)
  kStaleCommand,     // command older than the command timeout when it arrived
  kWatchdogStop,     // the base stopped itself: no command for command_timeout
  kEstop,            // e-stop pressed (counted on each press)
  kStall,            // motor stall reported (counted on each onset)
  kLinkTimeout,      // no report from the base within its period (real links)
  kProtocolError,    // bad checksum / unexpected frame (real links)
  kCount
};
constexpr std::size_t kBaseFailureKinds = static_cast<std::size_t>(BaseFailure::kCount);
const char* toString(BaseFailure kind);

struct BaseHealth {
  HealthLevel level = HealthLevel::kOk;
  std::array<std::uint32_t, kBaseFailureKinds> failures{};  // counts since configure(), by BaseFailure
  std::uint32_t count(BaseFailure kind) const { return failures[static_cast<std::size_t>(kind)]; }
};
static_assert(std::is_trivially_copyable_v<BaseHealth>);

// The command watchdog every base obeys: with no command for
// `timeout_ns` the base stops by itself and resumes when commands return.
// ARCOS does this in the controller (about 2 s); the AgileX base after
// 500 ms; drivers whose device lacks one run this rule themselves.
class CommandWatchdog {
 public:
  explicit CommandWatchdog(std::int64_t timeout_ns = kArcosTimeoutNs) : timeout_ns_(timeout_ns) {}
  static constexpr std::int64_t kArcosTimeoutNs = 2'000'000'000;

  void feed(std::int64_t now_ns) {
    last_ns_ = now_ns;
    fed_ = true;
  }
  // True when never fed or the last command is more than timeout_ns old.
  bool expired(std::int64_t now_ns) const { return !fed_ || now_ns - last_ns_ > timeout_ns_; }
  void reset() { fed_ = false; }
  bool fed() const { return fed_; }
  std::int64_t timeoutNs() const { return timeout_ns_; }

 private:
  std::int64_t timeout_ns_;
  std::int64_t last_ns_ = 0;
  bool fed_ = false;
};

// The base driver. Lifecycle as in lifecycle.hpp: configure() opens and
// checks the link and resets the odometry, activate() enables the motors,
// deactivate() stops and disables them. Errors say which step failed and why.
//
// send() and latestOdometry() are for the control task: they never block and
// never allocate. A base stops by itself when no command arrived for its
// command timeout (CommandWatchdog), whatever the last command said.
class BaseDriver {
 public:
  virtual ~BaseDriver() = default;
  BaseDriver() = default;
  BaseDriver(const BaseDriver&) = delete;
  BaseDriver& operator=(const BaseDriver&) = delete;

  virtual Expected<void> configure() = 0;
  virtual Expected<void> activate() = 0;
  virtual Expected<void> deactivate() = 0;
  virtual LifecycleState state() const = 0;

  // Queues a velocity set-point. Returns false (and counts the failure kind)
  // when the command was dropped: not ACTIVE, non-finite, stale, or the link
  // queue is full. Commands beyond the base's limits are clamped, not dropped.
  virtual bool send(const BaseCommand& command) = 0;
  // Fills `odometry` with the newest report; false when there is none yet.
  // The stamp tells its age (the safety task checks it).
  virtual bool latestOdometry(BaseOdometry& odometry) const = 0;
  virtual BaseHealth health() const = 0;
  virtual std::int64_t commandTimeoutNs() const = 0;

  // Where a real link does its non-blocking I/O (the Pioneer's serial port:
  // read SIPs, write the pending set-point, keep-alive, reconnect). The
  // firmware's io task calls it every period (20 Hz: the link is serviced
  // at least every 50 ms); it never blocks and never allocates. Bases whose
  // device needs no servicing (the simulated ones) leave it empty.
  virtual void service(std::int64_t now_ns) { static_cast<void>(now_ns); }
};

}  // namespace vigil::drivers
