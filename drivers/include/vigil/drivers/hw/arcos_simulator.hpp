#pragma once
// The far end of the Pioneer's serial link: an ARCOS controller simulated on
// a pseudo-terminal (shared/docs/protocols.md §1). The driver opens the pty's
// slave (or a stable symlink to it, as udev's /dev/serial/by-id gives a real
// adapter) exactly as it would open /dev/ttyUSB0.
//
// step(now_ns) is non-blocking and does one controller cycle: reads what
// the host sent, drops packets with a bad checksum (counted), answers
// SYNC0/1/2 (SYNC2 with name, class, subclass), handles OPEN, CLOSE, PULSE,
// ENABLE, VEL, RVEL, VEL2, SETO, STOP, ESTOP, HOSTBAUD, drives the plant,
// stops it on the 2 s command watchdog (resumes when commands return) and
// sends a SIP every 100 ms while open.
//
// The plant is pluggable (ArcosPlant): by default a unicycle with the
// controller's acceleration limits; the simulated world's base can sit
// behind it instead (the firmware then drives the world over the real
// protocol). Fault injection for tests: corrupt bytes, a wrong checksum, a
// truncated packet, silence, unplug / plug in again, e-stop, stall.
// Not thread-safe: one thread steps it and calls the fault injectors.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "vigil/drivers/hw/arcos_protocol.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::drivers::hw {

// What the controller drives. Odometry is the plant's own (encoder) pose;
// the controller tracks its changes into its position counters.
struct ArcosPlantState {
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;
  double left_mps = 0.0;  // wheel speeds as the encoders count them
  double right_mps = 0.0;
  bool stalled = false;
};

class ArcosPlant {
 public:
  virtual ~ArcosPlant() = default;
  // The controller's set-point (already limited to 1200 mm/s, 300 deg/s).
  virtual void command(double linear_mps, double angular_radps, std::int64_t now_ns) = 0;
  // Advances to now_ns (a plant stepped by someone else ignores it).
  virtual void advance(std::int64_t now_ns) = 0;
  virtual ArcosPlantState state() const = 0;
};

struct UnicyclePlantParams {
  double linear_accel_mps2 = 0.3;                    // ARCOS SETA/SETRA defaults (p3at-sh)
  double angular_accel_radps2 = 1.7453292519943295;  // 100 deg/s^2
  double track_m = 0.6;                              // for the wheel speeds in the SIP
};

// The default plant: speed ramps within the acceleration limits, exact
// unicycle integration.
class UnicyclePlant final : public ArcosPlant {
 public:
  explicit UnicyclePlant(const UnicyclePlantParams& params = {}) : params_(params) {}
  void command(double linear_mps, double angular_radps, std::int64_t now_ns) override;
  void advance(std::int64_t now_ns) override;
  ArcosPlantState state() const override;
  void setStalled(bool stalled) { stalled_ = stalled; }
  double linearMps() const { return v_; }
  double angularRadps() const { return w_; }

 private:
  UnicyclePlantParams params_;
  double target_v_ = 0.0, target_w_ = 0.0;
  double v_ = 0.0, w_ = 0.0;
  double x_ = 0.0, y_ = 0.0, th_ = 0.0;
  bool stalled_ = false;
  bool started_ = false;
  std::int64_t last_ns_ = 0;
};

struct ArcosSimulatorParams {
  // A symlink re-pointed at the pty slave on every plug-in (empty: none; the
  // driver then uses slavePath()).
  std::string link_path;
  std::string name = "Vigil-sim";
  std::string robot_class = "Pioneer";
  std::string subclass = "p3at-sh";
  std::int64_t sip_period_ns = 100'000'000;      // §1: every 100 ms
  std::int64_t watchdog_ns = 2'000'000'000;      // §1: about 2 s
  double max_linear_mps = 1.2;                   // §1 p3at-sh
  double max_angular_radps = 5.235987755982989;  // 300 deg/s
  double track_m = 0.6;                          // VEL2 wheels -> (v, w), SIP wheel speeds
  std::uint8_t battery_dv = 130;                 // 13.0 V
  std::vector<arcos::SonarReading> sonars;       // sent in every SIP (tolerated by the driver)
};

struct ArcosSimulatorCounts {
  std::uint64_t packets = 0;       // good packets from the host
  std::uint64_t bad_checksum = 0;  // dropped
  std::uint64_t bad_length = 0;
  std::uint64_t garbage_bytes = 0;
  std::uint64_t sips = 0;
  std::uint64_t bytes_written = 0;  // into the pty
  std::uint32_t watchdog_stops = 0;
  std::uint32_t opens = 0;
  std::uint32_t closes = 0;
  std::array<std::uint32_t, 256> commands{};  // per command number, while open
  std::array<std::uint32_t, 3> syncs{};       // SYNC0/1/2 answered
  std::uint32_t count(arcos::Command c) const { return commands[static_cast<std::size_t>(c)]; }
};

class ArcosSimulator {
 public:
  // `plant`: nullptr for the built-in unicycle. Not owned; must outlive this.
  explicit ArcosSimulator(ArcosSimulatorParams params, ArcosPlant* plant = nullptr);
  ~ArcosSimulator();
  ArcosSimulator(const ArcosSimulator&) = delete;
  ArcosSimulator& operator=(const ArcosSimulator&) = delete;

  // Opens the pty (posix_openpt, grantpt, unlockpt, raw mode) and the link.
  Expected<void> start();
  // What the driver opens: link_path when set, else the slave's path.
  const std::string& devicePath() const;
  const std::string& slavePath() const { return slave_path_; }

  // One controller cycle at now_ns; never blocks.
  void step(std::int64_t now_ns);

  // The plant behind the controller (may be swapped between steps; the
  // position counters carry on, as when the robot is carried by hand).
  void setPlant(ArcosPlant* plant);

  // For a lockstep simulation (one thread: nobody reads either end
  // meanwhile), where simulated time does not wait for the kernel: block up
  // to timeout_ms until all that the last step() wrote is readable at the
  // slave (waitDelivered), or until `bytes` are readable here
  // (waitReceivable: what the host wrote since the last step). True when
  // they are. Never used by the driver.
  bool waitDelivered(int timeout_ms) const;
  bool waitReceivable(std::size_t bytes, int timeout_ms) const;

  // ---- Fault injection
  void corruptNextBytes(std::size_t n) { corrupt_left_ += n; }  // XOR 0x5A into the next n bytes sent
  void wrongChecksumNext(int packets = 1) { bad_checksum_left_ += packets; }
  void truncateNextPacket() { truncate_next_ = true; }  // the next SIP is cut after half its bytes
  void goSilent(std::int64_t now_ns, std::int64_t duration_ns) { silent_until_ns_ = now_ns + duration_ns; }
  void wrongSyncEchoNext(int replies = 1) { wrong_echo_left_ += replies; }  // answer a SYNC with a SIP
  // The adapter pulled out: the pty closes (the driver's reads fail), the
  // controller loses power (closed, motors off, counters zero).
  void unplug();
  // Plugged in again: a new pty, the symlink re-pointed at it.
  Expected<void> plugIn();
  bool pluggedIn() const { return master_ >= 0; }
  void setEstop(bool pressed);
  void setStalled(bool stalled) { stalled_ = stalled; }

  // ---- What happened
  const ArcosSimulatorCounts& counts() const { return counts_; }
  bool open() const { return state_ == State::kOpen; }
  bool motorsEnabled() const { return motors_; }
  bool estop() const { return estop_; }
  int hostBaud() const { return host_baud_; }
  double setpointLinearMps() const { return set_v_; }
  double setpointAngularRadps() const { return set_w_; }
  // The controller's position counters (mm, 4096/turn) as doubles.
  double xMm() const { return x_mm_; }
  double yMm() const { return y_mm_; }
  double headingRad() const { return th_; }
  ArcosPlantState plantState() const { return plant_->state(); }

 private:
  enum class State : std::uint8_t { kSync0, kSync1, kSync2, kReady, kOpen };
  void handle(const std::uint8_t* payload, std::size_t size, std::int64_t now_ns);
  void send(const arcos::Frame& f);
  void flushOut();
  void sendSip(std::int64_t now_ns);
  void trackPlant();
  void closeConnection();

  ArcosSimulatorParams params_;
  UnicyclePlant own_plant_;
  ArcosPlant* plant_;
  int master_ = -1;
  int slave_hold_ = -1;  // keeps the slave's termios raw while the driver reopens
  std::string slave_path_;
  arcos::PacketParser parser_;
  ArcosSimulatorCounts counts_{};
  std::vector<std::uint8_t> out_;   // bytes waiting for the pty to take them
  std::size_t deliver_target_ = 0;  // slave input queue length once the last write arrived

  State state_ = State::kSync0;
  bool motors_ = false;
  bool estop_ = false;
  bool stalled_ = false;
  int host_baud_ = 9600;
  double set_v_ = 0.0, set_w_ = 0.0;
  std::int64_t last_command_ns_ = 0;
  bool watchdog_tripped_ = false;
  std::int64_t next_sip_ns_ = 0;
  std::int64_t now_ns_ = 0;

  // Position counters, tracked from the plant's odometry changes.
  double x_mm_ = 0.0, y_mm_ = 0.0, th_ = 0.0;
  bool plant_seen_ = false;
  ArcosPlantState last_plant_{};

  std::size_t corrupt_left_ = 0;
  int bad_checksum_left_ = 0;
  bool truncate_next_ = false;
  std::int64_t silent_until_ns_ = 0;
  int wrong_echo_left_ = 0;
};

}  // namespace vigil::drivers::hw
