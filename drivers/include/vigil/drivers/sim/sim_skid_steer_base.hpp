#pragma once
// A simulated skid-steer base behind the BaseDriver interface, shaped after a
// Pioneer P3-AT under ARCOS. Lockstep: the world advances the injected clock
// and then calls step(dt) with the same interval; nothing here reads a clock
// of its own or allocates after construction.
// Not thread-safe: the lockstep world calls send(), step() and the readers
// from one thread (a real driver sits behind SPSC queues instead).
//
// Model, in the order a command travels:
//  1. send() puts the set-point into a fixed delay ring; it takes effect
//     control_latency_s after it arrived (serial link + controller cycle).
//  2. The controller clamps it to the speed limits, ramps towards it within
//     the acceleration limits, stops on its command watchdog, on e-stop, or
//     when deactivated.
//  3. It turns (v, w) into wheel speeds with the track it believes in and
//     servoes the wheels to those speeds *as its encoders count them*.
//  4. The ground moves the wheels less than the encoders say by the encoder
//     scale error (odometry reads `encoder_scale` times the true distance),
//     and a slipping wheel moves less still; the body turns with the true
//     effective track (skid-steer: wider than the wheel separation).
//  5. Odometry integrates the encoder distances (plus noise) with the
//     believed track, reported every odometry_period_s (ARCOS SIP: 100 ms).
#include <array>
#include <cstdint>
#include <random>

#include "vigil/drivers/base.hpp"
#include "vigil/drivers/sim/pose.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers::sim {

struct SimSkidSteerParams {
  // Geometry. Skid steer turns about an instantaneous centre further out
  // than the wheels: effective track = skid_track_factor x wheel separation.
  double wheel_separation_m = 0.40;  // P3-AT, left to right wheel centres (approximate)
  double skid_track_factor = 1.5;
  // The controller's belief of the effective track is off by this fraction
  // (used for commanding and for odometry): believed = true x (1 + error).
  double track_error = 0.02;

  // ARCOS limits on the controller's (encoder-frame) speeds: protocols.md,
  // p3at-sh: 1200 mm/s, 300 deg/s. Accelerations are the SETA/SETRA values.
  double max_linear_mps = 1.2;
  double max_angular_radps = 5.235987755982989;  // 300 deg/s
  double max_wheel_mps = 1.2;                    // both wheels scaled down together above it
  double linear_accel_mps2 = 0.3;
  double linear_decel_mps2 = 0.3;
  double angular_accel_radps2 = 1.7453292519943295;  // 100 deg/s^2
  double angular_decel_radps2 = 1.7453292519943295;

  double control_latency_s = 0.05;
  std::int64_t command_timeout_ns = CommandWatchdog::kArcosTimeoutNs;
  double odometry_period_s = 0.1;  // 0: a report every step

  // Odometry errors.
  double encoder_scale = 1.03;              // odometry distance / true distance
  double wheel_noise_m_per_sqrt_m = 0.005;  // per wheel: error std grows with sqrt(distance)
  double slip_rate_per_m = 0.02;            // slip onsets per metre of wheel travel (encoder count)
  double slip_fraction = 0.2;  // a slipping wheel's ground distance is (1 - this) x its encoder's
  double slip_length_m = 0.2;  // wheel travel one slip event lasts

  std::uint64_t seed = 1;
  Pose2D start_pose{};  // true pose at configure()

  // Exact kinematics and odometry (no track, scale, noise or slip errors);
  // latency, limits and the watchdog stay.
  static SimSkidSteerParams ideal();
  double trueTrackM() const { return wheel_separation_m * skid_track_factor; }
  double believedTrackM() const { return trueTrackM() * (1.0 + track_error); }
};

class SimSkidSteerBase final : public BaseDriver {
 public:
  // Commands in flight at once: 64 covers 50 Hz commands over 1.2 s latency.
  static constexpr std::size_t kDelayRingCapacity = 64;

  SimSkidSteerBase(const SimSkidSteerParams& params, const rtos::Clock& clock);

  // Checks the parameters (error names the bad one), puts the robot at
  // start_pose, zeroes odometry, counts and the random stream (re-seeded).
  Expected<void> configure() override;
  Expected<void> activate() override;
  Expected<void> deactivate() override;
  LifecycleState state() const override { return lifecycle_.state(); }

  bool send(const BaseCommand& command) override;
  bool latestOdometry(BaseOdometry& odometry) const override;
  BaseHealth health() const override;
  std::int64_t commandTimeoutNs() const override { return params_.command_timeout_ns; }

  // Advances the physics by dt_s, ending at the clock's now(). Call after the
  // world advanced the clock by dt_s. Does nothing before configure().
  void step(double dt_s);

  // Ground truth, for the world simulator and for tests.
  Pose2D truePose() const { return true_pose_; }
  double trueLinearMps() const { return true_linear_mps_; }
  double trueAngularRadps() const { return true_angular_radps_; }
  double trueDistanceM() const { return true_distance_m_; }
  std::uint32_t slipEvents() const { return slip_events_; }
  bool slipping() const { return slip_remaining_m_ > 0.0; }

  // E-stop: motors lose power and the robot stops at once. After release
  // the motors stay off until deactivate() + activate() (the P3-AT needs
  // ENABLE again after its e-stop).
  void setEstop(bool pressed);
  // The robot carried somewhere by hand (at rest): the true pose jumps, the
  // wheel odometry does not see it.
  void carryTo(const Pose2D& pose);
  // Wheels blocked (robot against an obstacle): nothing moves, stall flag set.
  void setStalled(bool stalled);

  const SimSkidSteerParams& params() const { return params_; }

 private:
  struct Pending {
    std::int64_t due_ns;
    double linear_mps;
    double angular_radps;
  };
  void count(BaseFailure kind) { ++health_.failures[static_cast<std::size_t>(kind)]; }
  void applyDueCommands(std::int64_t now_ns);
  void publish(std::int64_t now_ns);

  SimSkidSteerParams params_;
  const rtos::Clock* clock_;
  Lifecycle lifecycle_;
  CommandWatchdog watchdog_;
  BaseHealth health_{};

  std::array<Pending, kDelayRingCapacity> ring_{};
  std::size_t ring_head_ = 0;  // oldest entry
  std::size_t ring_size_ = 0;

  double setpoint_linear_mps_ = 0.0;  // latest command that reached the controller
  double setpoint_angular_radps_ = 0.0;
  double ramp_linear_mps_ = 0.0;  // controller's ramped set-point (encoder frame)
  double ramp_angular_radps_ = 0.0;
  bool motors_enabled_ = false;
  bool estop_ = false;
  bool stalled_ = false;
  bool watchdog_stopped_ = false;

  Pose2D true_pose_{};
  double true_linear_mps_ = 0.0;
  double true_angular_radps_ = 0.0;
  double true_distance_m_ = 0.0;

  BaseOdometry odometry_{};  // integrated every step
  BaseOdometry report_{};    // what latestOdometry() gives
  bool have_report_ = false;
  std::int64_t next_report_ns_ = 0;

  std::mt19937_64 rng_;
  std::normal_distribution<double> gauss_{0.0, 1.0};
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  double slip_remaining_m_ = 0.0;
  bool slip_left_ = false;
  std::uint32_t slip_events_ = 0;
};

}  // namespace vigil::drivers::sim
