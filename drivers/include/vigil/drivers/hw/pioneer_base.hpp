#pragma once
// The Pioneer P3-AT base over its serial port (ARCOS, shared/docs/protocols.md
// §1) behind the BaseDriver interface.
//
//   configure()  opens the port raw, finds the controller's baud (p2os's
//                list, 200 ms per handshake step), SYNC0/1/2 with a restart
//                (CLOSE, flush, again) on a wrong echo, reads the robot's
//                name/class/subclass from the SYNC2 reply, OPEN, PULSE,
//                HOSTBAUD to the configured rate, SETO. Blocks (poll) for at
//                most the handshake's bounded time: not on the control task.
//   activate()   ENABLE 1.        deactivate()  VEL 0, RVEL 0, ENABLE 0.
//   shutdown() / destructor: STOP, then CLOSE.
//
// Threads: send() (control and safety tasks) stores the newest set-point in
// one atomic word; latestOdometry() reads a seqlock; neither does I/O,
// blocks or allocates. All I/O is in service(now_ns), called by the
// firmware's io task (20 Hz): it reads what the port has, parses SIPs into
// the odometry, writes VEL + RVEL (or VEL2) at the command rate when a
// set-point is pending, PULSE when nothing went out for 500 ms, notices a
// silent or vanished link (kLinkTimeout, HealthLevel::kFailed, odometry
// stamps stop so the safety task stops the robot) and reconnects in bounded
// non-blocking steps (reopen, handshake, OPEN, ENABLE again if active),
// the odometry carrying on from where it was. The lifecycle calls and
// service() must not run at the same time.
#include <array>
#include <atomic>
#include <cstdint>
#include <string>

#include "vigil/drivers/base.hpp"
#include "vigil/drivers/hw/arcos_protocol.hpp"
#include "vigil/drivers/hw/serial_port.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers::hw {

struct PioneerParams {
  std::string device = "/dev/ttyUSB0";
  int baud = 38400;                                 // HOSTBAUD to this once connected (P3-AT: 38400)
  double command_rate_hz = 20.0;                    // VEL + RVEL (or VEL2) at most this often
  std::int64_t link_timeout_ns = 500'000'000;       // no SIP this long: link lost
  bool use_vel2 = false;                            // wheel speeds (VEL2) instead of VEL + RVEL
  double track_m = 0.6;                             // for VEL2: wheel speeds = v -+ w * track / 2
  double max_linear_mps = 1.2;                      // §1 p3at-sh limits
  double max_angular_radps = 5.235987755982989;     // 300 deg/s
  std::int64_t pulse_idle_ns = 500'000'000;         // PULSE after this long without a command (ARIA)
  std::int64_t sync_step_timeout_ns = 200'000'000;  // p2os: 200 ms per handshake step
  int configure_rounds = 2;                         // passes over the baud list in configure()
  std::int64_t reconnect_period_ns = 500'000'000;   // between reconnect rounds
  std::int64_t command_timeout_ns = CommandWatchdog::kArcosTimeoutNs;  // the controller's watchdog
  bool reset_odometry = true;                                          // SETO at configure()
};

// What the handshake learnt and the link's own counters (for tests and the log).
struct PioneerLinkInfo {
  std::array<char, 32> name{};
  std::array<char, 32> robot_class{};
  std::array<char, 32> subclass{};
  int baud = 0;                     // the port's rate now
  std::uint32_t connects = 0;       // successful handshakes (configure + reconnects)
  std::uint32_t sync_restarts = 0;  // wrong echoes answered with CLOSE + again
  std::uint64_t sips = 0;
  std::uint64_t bytes_written = 0;
  arcos::PacketParser::Counts parser{};
};

class PioneerBase final : public BaseDriver {
 public:
  // p2os's order of bauds to try (§1).
  static constexpr std::array<int, 5> kBaudList = {9600, 38400, 19200, 115200, 57600};

  PioneerBase(PioneerParams params, const rtos::Clock& clock);
  ~PioneerBase() override;

  Expected<void> configure() override;
  Expected<void> activate() override;
  Expected<void> deactivate() override;
  LifecycleState state() const override { return lifecycle_.state(); }

  bool send(const BaseCommand& command) override;
  bool latestOdometry(BaseOdometry& odometry) const override;
  BaseHealth health() const override;
  std::int64_t commandTimeoutNs() const override { return params_.command_timeout_ns; }
  void service(std::int64_t now_ns) override;

  // STOP, then CLOSE, then the port is closed (also done by the destructor).
  void shutdown();

  bool linked() const { return link_.load(std::memory_order_acquire) == Link::kLinked; }
  // Copy of the link info; call from the thread that calls service().
  PioneerLinkInfo linkInfo() const;
  const PioneerParams& params() const { return params_; }

 private:
  enum class Link : std::uint8_t { kDown, kSync0, kSync1, kSync2, kLinked };

  void count(BaseFailure kind) {
    failures_[static_cast<std::size_t>(kind)].fetch_add(1, std::memory_order_relaxed);
  }
  bool writeFrame(const arcos::Frame& f);
  // Handshake steps (configure() and the reconnect in service()).
  bool startRound(std::int64_t now_ns);  // reopen at the current baud, SYNC0
  void onPacket(const std::uint8_t* payload, std::size_t size, std::int64_t now_ns);
  void onSip(const arcos::Sip& sip, std::int64_t now_ns);
  void linkLost(std::int64_t now_ns);
  void established(std::int64_t now_ns);
  void readInput(std::int64_t now_ns);
  void writeCommand(std::int64_t now_ns);
  void publish(const BaseOdometry& odometry);

  PioneerParams params_;
  const rtos::Clock* clock_;
  Lifecycle lifecycle_;
  SerialPort port_;
  arcos::PacketParser parser_;
  std::uint64_t parser_errors_seen_ = 0;
  std::uint64_t garbage_seen_ = 0;

  std::atomic<Link> link_{Link::kDown};
  std::size_t baud_index_ = 0;
  int restarts_this_baud_ = 0;
  std::int64_t step_deadline_ns_ = 0;
  std::int64_t next_round_ns_ = 0;
  bool configuring_ = false;    // handshake inside configure(): SETO after OPEN
  bool motors_wanted_ = false;  // ACTIVE: ENABLE 1 again after a reconnect

  // The set-point: linear mm/s and angular centi-deg/s (int16 each) and a
  // sequence number in one word, so that two senders never tear it.
  std::atomic<std::uint64_t> command_word_{0};
  std::uint32_t command_seq_sent_ = 0;
  std::int64_t last_command_write_ns_ = 0;
  std::int64_t last_write_ns_ = 0;

  // Odometry, rebuilt from the SIPs.
  arcos::PositionUnwrapper unwrap_x_, unwrap_y_;
  arcos::HeadingUnwrapper unwrap_th_;
  bool rebase_ = true;                                      // the next SIP continues the pose published last
  double base_x_m_ = 0.0, base_y_m_ = 0.0, base_th_ = 0.0;  // controller pose -> ours
  double sip0_x_m_ = 0.0, sip0_y_m_ = 0.0, sip0_th_ = 0.0;
  BaseOdometry odometry_{};  // service()'s copy
  bool have_odometry_ = false;
  std::int64_t last_sip_ns_ = 0;
  bool was_stalled_ = false, was_estop_ = false;

  // Seqlock for latestOdometry(): words written by service() only.
  static constexpr std::size_t kOdometryWords = (sizeof(BaseOdometry) + 7) / 8;
  mutable std::atomic<std::uint32_t> odo_seq_{0};
  std::array<std::atomic<std::uint64_t>, kOdometryWords> odo_words_{};
  std::atomic<bool> odo_valid_{false};

  std::array<std::atomic<std::uint32_t>, kBaseFailureKinds> failures_{};
  PioneerLinkInfo info_{};
  std::array<std::uint8_t, 512> rx_{};
};

}  // namespace vigil::drivers::hw
