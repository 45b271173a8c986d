// The simulated skid-steer base: kinematics, latency, limits, watchdog,
// e-stop, odometry error model, determinism and no heap in step().
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "allocation_counter.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/rtos/clock.hpp"

namespace {

using vigil::drivers::BaseCommand;
using vigil::drivers::BaseFailure;
using vigil::drivers::BaseOdometry;
using vigil::drivers::HealthLevel;
using vigil::drivers::LifecycleState;
using vigil::drivers::sim::SimSkidSteerBase;
using vigil::drivers::sim::SimSkidSteerParams;
using vigil::rtos::ManualClock;

constexpr double kDt = 0.01;
constexpr std::int64_t kDtNs = 10'000'000;

// Lockstep world: advance the clock, send, step.
struct Rig {
  explicit Rig(const SimSkidSteerParams& p) : base(p, clock) {
    auto c = base.configure();
    EXPECT_TRUE(c) << c.error().message;
    auto a = base.activate();
    EXPECT_TRUE(a) << a.error().message;
  }
  double t() const { return static_cast<double>(clock.now()) * 1e-9; }
  // One 10 ms tick; sends when `send` is set.
  void tick(double v, double w, bool send = true) {
    clock.advance(kDtNs);
    if (send) base.send(BaseCommand{clock.now(), v, w});
    base.step(kDt);
  }
  void run(double seconds, double v, double w, bool send = true) {
    const int n = static_cast<int>(std::lround(seconds / kDt));
    for (int i = 0; i < n; ++i) tick(v, w, send);
  }
  ManualClock clock;
  SimSkidSteerBase base;
};

SimSkidSteerParams noLatency(SimSkidSteerParams p) {
  p.control_latency_s = 0.0;
  return p;
}

TEST(SimBaseKinematics, StraightLineCoversRampedDistance) {
  Rig rig(SimSkidSteerParams::ideal());
  const double v = 0.5, T = 10.0, a = rig.base.params().linear_accel_mps2,
               lat = rig.base.params().control_latency_s;
  rig.run(T, v, 0.0);
  const auto pose = rig.base.truePose();
  // Trapezoid: latency, then ramp at a, then cruise.
  EXPECT_NEAR(pose.x_m, v * (T - lat - v / (2 * a)), 0.01);
  EXPECT_NEAR(pose.y_m, 0.0, 1e-12);
  EXPECT_NEAR(pose.heading_rad, 0.0, 1e-12);
  EXPECT_NEAR(rig.base.trueLinearMps(), v, 1e-12);
  BaseOdometry odo;
  ASSERT_TRUE(rig.base.latestOdometry(odo));
  EXPECT_NEAR(odo.x_m, pose.x_m, 0.5 * 0.1 + 1e-9);  // the report is at most one SIP period old
  EXPECT_NEAR(odo.linear_mps, v, 1e-12);
}

TEST(SimBaseKinematics, TurningRadiusIsLinearOverAngular) {
  Rig rig(SimSkidSteerParams::ideal());
  const double v = 0.3, w = 0.6;  // R = 0.5 m
  rig.run(3.0, v, w);             // past the ramps
  std::vector<double> radii;
  const auto p0 = rig.base.truePose();
  const double cx = p0.x_m - 0.5 * std::sin(p0.heading_rad), cy = p0.y_m + 0.5 * std::cos(p0.heading_rad);
  for (int i = 0; i < 1200; ++i) {  // more than a full turn
    rig.tick(v, w);
    const auto p = rig.base.truePose();
    EXPECT_NEAR(std::hypot(p.x_m - cx, p.y_m - cy), 0.5, 1e-4);
  }
  EXPECT_NEAR(rig.base.trueLinearMps() / rig.base.trueAngularRadps(), 0.5, 1e-9);
  EXPECT_GT(rig.base.truePose().heading_rad, 2 * std::numbers::pi);  // unwrapped
}

TEST(SimBaseKinematics, TrackAndScaleErrorsBendTheTrueCurve) {
  // The controller turns w into wheel speeds with the track it believes in;
  // the body turns with the true one: R_true = (v/w) * B_true / B_believed.
  auto p = SimSkidSteerParams::ideal();
  p.track_error = 0.05;
  p.encoder_scale = 1.03;
  Rig rig(p);
  rig.run(4.0, 0.3, 0.6);
  EXPECT_NEAR(rig.base.trueLinearMps() / rig.base.trueAngularRadps(), 0.5 / 1.05, 1e-9);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.3 / 1.03, 1e-9);  // wheels servoed on encoders that read 3 % long
}

TEST(SimBaseKinematics, WheelSpeedLimitKeepsTheCurvature) {
  Rig rig(noLatency(SimSkidSteerParams::ideal()));
  rig.run(8.0, 1.2, 3.0);  // wheels would need 1.2 +- 0.9 m/s
  EXPECT_NEAR(rig.base.trueLinearMps() / rig.base.trueAngularRadps(), 0.4, 1e-9);
  const double half = 0.5 * rig.base.params().believedTrackM();
  EXPECT_NEAR(rig.base.trueLinearMps() + rig.base.trueAngularRadps() * half, 1.2, 1e-9);
}

class SimBaseLatency : public ::testing::TestWithParam<double> {};

TEST_P(SimBaseLatency, ResponseStartsAfterTheConfiguredLatency) {
  auto p = SimSkidSteerParams::ideal();
  p.control_latency_s = GetParam();
  Rig rig(p);
  rig.run(1.0, 0.0, 0.0);
  const double t_cmd = rig.t() + kDt;
  double t_move = -1.0;
  for (int i = 0; i < 100 && t_move < 0; ++i) {
    rig.tick(0.5, 0.0);
    if (rig.base.trueLinearMps() > 0.0) t_move = rig.t();
  }
  ASSERT_GT(t_move, 0.0);
  EXPECT_NEAR(t_move - t_cmd, GetParam(), 0.5 * kDt);
}
INSTANTIATE_TEST_SUITE_P(Latencies, SimBaseLatency, ::testing::Values(0.0, 0.05, 0.12, 0.3));

TEST(SimBaseLimits, LinearAccelerationAndDecelerationAreLimited) {
  auto p = noLatency(SimSkidSteerParams::ideal());
  p.linear_accel_mps2 = 0.3;
  p.linear_decel_mps2 = 0.6;
  Rig rig(p);
  double prev = 0.0;
  for (int i = 0; i < 100; ++i) {
    rig.tick(1.0, 0.0);
    EXPECT_LE(rig.base.trueLinearMps() - prev, 0.3 * kDt + 1e-12);
    prev = rig.base.trueLinearMps();
  }
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.3, 1e-9);  // 1 s at 0.3 m/s^2
  rig.run(0.5, 0.0, 0.0);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9);  // 0.3 m/s at 0.6 m/s^2
}

TEST(SimBaseLimits, AngularAccelerationIsLimited) {
  Rig rig(noLatency(SimSkidSteerParams::ideal()));
  rig.run(0.5, 0.0, 2.0);
  EXPECT_NEAR(rig.base.trueAngularRadps(), 0.5 * rig.base.params().angular_accel_radps2, 1e-9);
}

TEST(SimBaseLimits, SpeedsAreClampedToThePioneerLimits) {
  auto p = noLatency(SimSkidSteerParams::ideal());
  p.max_wheel_mps = 100.0;  // isolate the linear and angular limits
  Rig rig(p);
  rig.run(8.0, 5.0, 0.0);
  EXPECT_NEAR(rig.base.trueLinearMps(), 1.2, 1e-9);
  rig.run(8.0, 0.0, 20.0);
  EXPECT_NEAR(rig.base.trueAngularRadps(), 300.0 * std::numbers::pi / 180.0, 1e-9);
}

class SimBaseWatchdog : public ::testing::TestWithParam<double> {};

TEST_P(SimBaseWatchdog, StopsByItselfWhenCommandsStopAndResumesWhenTheyReturn) {
  auto p = SimSkidSteerParams::ideal();
  const double timeout = GetParam();
  p.command_timeout_ns = static_cast<std::int64_t>(timeout * 1e9);
  Rig rig(p);
  rig.run(3.0, 0.3, 0.0);
  const double t_last = rig.t();
  rig.run(timeout - 0.05 + p.control_latency_s, 0.0, 0.0, /*send=*/false);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.3, 1e-9) << "stopped before the timeout";
  EXPECT_EQ(rig.base.health().count(BaseFailure::kWatchdogStop), 0U);
  rig.run(0.1 + 0.3 / p.linear_decel_mps2, 0.0, 0.0, false);
  EXPECT_EQ(rig.base.trueLinearMps(), 0.0)
      << "still moving " << rig.t() - t_last << " s after the last command";
  EXPECT_EQ(rig.base.health().count(BaseFailure::kWatchdogStop), 1U);
  EXPECT_EQ(rig.base.health().level, HealthLevel::kDegraded);
  rig.run(2.0, 0.3, 0.0);
  EXPECT_GT(rig.base.trueLinearMps(), 0.29);
  EXPECT_EQ(rig.base.health().level, HealthLevel::kOk);
  EXPECT_EQ(rig.base.health().count(BaseFailure::kWatchdogStop), 1U);
}
INSTANTIATE_TEST_SUITE_P(Timeouts, SimBaseWatchdog, ::testing::Values(2.0, 0.5));

TEST(SimBaseSafety, EstopStopsAtOnceAndNeedsReEnable) {
  Rig rig(SimSkidSteerParams::ideal());
  rig.run(3.0, 0.3, 0.2);
  rig.base.setEstop(true);
  rig.tick(0.3, 0.2);
  EXPECT_EQ(rig.base.trueLinearMps(), 0.0);
  EXPECT_EQ(rig.base.trueAngularRadps(), 0.0);
  rig.run(0.2, 0.3, 0.2);
  BaseOdometry odo;
  ASSERT_TRUE(rig.base.latestOdometry(odo));
  EXPECT_TRUE(odo.estop);
  EXPECT_FALSE(odo.motors_enabled);
  EXPECT_EQ(rig.base.health().count(BaseFailure::kEstop), 1U);
  EXPECT_FALSE(rig.base.deactivate() && rig.base.activate()) << "enabled with the e-stop pressed";
  rig.base.setEstop(false);
  rig.run(1.0, 0.3, 0.2);
  EXPECT_EQ(rig.base.trueLinearMps(), 0.0) << "motors came back without ENABLE";
  ASSERT_TRUE(rig.base.activate());
  rig.run(2.0, 0.3, 0.0);
  EXPECT_GT(rig.base.trueLinearMps(), 0.29);
}

TEST(SimBaseSafety, StallBlocksTheWheelsAndIsReported) {
  Rig rig(SimSkidSteerParams::ideal());
  rig.run(2.0, 0.3, 0.0);
  rig.base.setStalled(true);
  const auto before = rig.base.truePose();
  rig.run(0.5, 0.3, 0.0);
  EXPECT_EQ(rig.base.truePose().x_m, before.x_m);
  BaseOdometry odo;
  ASSERT_TRUE(rig.base.latestOdometry(odo));
  EXPECT_TRUE(odo.stalled);
  EXPECT_EQ(rig.base.health().count(BaseFailure::kStall), 1U);
}

TEST(SimBaseLifecycle, RefusesWrongOrderBadParamsAndStaleCommands) {
  ManualClock clock(5'000'000'000);
  auto p = SimSkidSteerParams::ideal();
  SimSkidSteerBase base(p, clock);
  EXPECT_FALSE(base.activate());
  EXPECT_FALSE(base.send(BaseCommand{clock.now(), 0.1, 0.0}));
  BaseOdometry odo;
  EXPECT_FALSE(base.latestOdometry(odo));
  EXPECT_EQ(base.health().level, HealthLevel::kFailed);
  ASSERT_TRUE(base.configure());
  EXPECT_EQ(base.state(), LifecycleState::kInactive);
  EXPECT_FALSE(base.send(BaseCommand{clock.now(), 0.1, 0.0}));
  EXPECT_EQ(base.health().count(BaseFailure::kCommandRejected), 1U);  // counts reset by configure()
  ASSERT_TRUE(base.activate());
  EXPECT_FALSE(base.configure()) << "re-configured while active";
  EXPECT_FALSE(base.send(BaseCommand{clock.now() - 3'000'000'000, 0.1, 0.0}));
  EXPECT_EQ(base.health().count(BaseFailure::kStaleCommand), 1U);
  EXPECT_FALSE(base.send(BaseCommand{clock.now(), std::nan(""), 0.0}));
  int accepted = 0;
  while (base.send(BaseCommand{clock.now(), 0.1, 0.0})) ++accepted;
  EXPECT_EQ(accepted, static_cast<int>(SimSkidSteerBase::kDelayRingCapacity));
  EXPECT_EQ(base.health().count(BaseFailure::kQueueFull), 1U);

  p.skid_track_factor = 0.5;
  SimSkidSteerBase bad(p, clock);
  auto r = bad.configure();
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("skid_track_factor"), std::string::npos) << r.error().message;
}

TEST(SimBaseOdometry, ReportsEverySipPeriod) {
  Rig rig(SimSkidSteerParams::ideal());
  std::vector<std::int64_t> stamps;
  BaseOdometry odo;
  for (int i = 0; i < 100; ++i) {
    rig.tick(0.2, 0.0);
    ASSERT_TRUE(rig.base.latestOdometry(odo));
    if (stamps.empty() || stamps.back() != odo.stamp_ns) stamps.push_back(odo.stamp_ns);
  }
  // The first step reports at once, then on the 100 ms grid from configure().
  ASSERT_EQ(stamps.size(), 11U);
  for (std::size_t i = 1; i < stamps.size(); ++i)
    EXPECT_EQ(stamps[i], static_cast<std::int64_t>(i) * 100'000'000);
}

SimSkidSteerParams scaleAndNoise(std::uint64_t seed) {
  auto p = SimSkidSteerParams::ideal();
  p.encoder_scale = 1.03;
  p.wheel_noise_m_per_sqrt_m = 0.005;
  p.odometry_period_s = 0.0;
  p.seed = seed;
  return p;
}

TEST(SimBaseOdometry, ScaleErrorMakesOdometryThreePercentLong) {
  Rig rig(scaleAndNoise(7));
  rig.run(100.0, 0.6, 0.0);
  BaseOdometry odo;
  ASSERT_TRUE(rig.base.latestOdometry(odo));
  ASSERT_GT(rig.base.trueDistanceM(), 55.0);
  EXPECT_NEAR(odo.distance_m / rig.base.trueDistanceM(), 1.03, 0.002);
}

TEST(SimBaseOdometry, NoiseGrowsWithTheSquareRootOfDistance) {
  // Per wheel the error std is sigma*sqrt(d): the mean of two wheels has
  // sigma*sqrt(D/2), the heading sigma*sqrt(2D)/B (D: encoder distance).
  constexpr int kRuns = 60;
  std::vector<double> dist_err, heading_err;
  double encoder_m = 0.0;
  for (int run = 0; run < kRuns; ++run) {
    Rig rig(scaleAndNoise(100 + static_cast<std::uint64_t>(run)));
    rig.run(40.0, 0.5, 0.0);
    BaseOdometry odo;
    ASSERT_TRUE(rig.base.latestOdometry(odo));
    encoder_m = 1.03 * rig.base.trueDistanceM();
    dist_err.push_back(odo.distance_m - encoder_m);
    heading_err.push_back(odo.heading_rad - rig.base.truePose().heading_rad);
  }
  const auto stats = [](const std::vector<double>& v) {
    double m = 0.0, s = 0.0;
    for (double x : v) m += x;
    m /= static_cast<double>(v.size());
    for (double x : v) s += (x - m) * (x - m);
    return std::pair{m, std::sqrt(s / static_cast<double>(v.size() - 1))};
  };
  const double sigma = 0.005, track = SimSkidSteerParams::ideal().believedTrackM();
  const double want_d = sigma * std::sqrt(encoder_m / 2.0),
               want_h = sigma * std::sqrt(2.0 * encoder_m) / track;
  const auto [md, sd] = stats(dist_err);
  const auto [mh, sh] = stats(heading_err);
  EXPECT_NEAR(sd / want_d, 1.0, 0.3) << "distance error std " << sd << " m, expected " << want_d;
  EXPECT_NEAR(sh / want_h, 1.0, 0.3) << "heading error std " << sh << " rad, expected " << want_h;
  EXPECT_LT(std::abs(md), 4.0 * want_d / std::sqrt(kRuns)) << "biased noise";
  EXPECT_LT(std::abs(mh), 4.0 * want_h / std::sqrt(kRuns)) << "biased noise";
}

TEST(SimBaseOdometry, EffectiveTrackErrorShowsInTheOdometryHeading) {
  auto p = SimSkidSteerParams::ideal();
  p.track_error = 0.02;
  p.encoder_scale = 1.03;
  Rig rig(p);
  rig.run(30.0, 0.0, 1.0);
  BaseOdometry odo;
  ASSERT_TRUE(rig.base.latestOdometry(odo));
  ASSERT_GT(rig.base.truePose().heading_rad, 20.0);
  // Encoders read scale x the true wheel travel; odometry divides by the believed track.
  EXPECT_NEAR(odo.heading_rad / rig.base.truePose().heading_rad, 1.03 / 1.02, 1e-3);
}

TEST(SimBaseOdometry, SlipEventsHappenAtTheConfiguredRate) {
  auto p = SimSkidSteerParams::ideal();
  p.slip_rate_per_m = 0.5;
  p.slip_length_m = 0.2;
  p.slip_fraction = 0.2;
  p.odometry_period_s = 0.0;
  // 5 x 400 m: about 900 events, so a rate 10 % off shows (3 sigma).
  std::uint32_t events = 0;
  double odo_m = 0.0, true_m = 0.0, max_heading_err = 0.0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    p.seed = seed;
    Rig rig(p);
    rig.run(400.0, 1.0, 0.0);
    BaseOdometry odo;
    ASSERT_TRUE(rig.base.latestOdometry(odo));
    events += rig.base.slipEvents();
    odo_m += odo.distance_m;
    true_m += rig.base.trueDistanceM();
    max_heading_err = std::max(max_heading_err, std::abs(odo.heading_rad - rig.base.truePose().heading_rad));
  }
  // No onset while a slip lasts (L plus the step that ends it):
  // events = rate * D / (1 + rate * (L + step travel)).
  const double rl = p.slip_rate_per_m * (p.slip_length_m + 1.0 * kDt);
  const double expected = p.slip_rate_per_m * odo_m / (1.0 + rl);
  EXPECT_NEAR(events, expected, 3.0 * std::sqrt(expected));
  // A slipping wheel covers (1 - f) of its encoder's distance, one wheel of two.
  const double slipping_share = p.slip_rate_per_m * p.slip_length_m / (1.0 + rl);
  EXPECT_NEAR(odo_m / true_m, 1.0 / (1.0 - 0.5 * p.slip_fraction * slipping_share), 0.002);
  EXPECT_GT(max_heading_err, 1e-3) << "slips should bend the path";

  p.slip_rate_per_m = 0.0;
  Rig none(p);
  none.run(100.0, 1.0, 0.0);
  EXPECT_EQ(none.base.slipEvents(), 0U);
}

// A varied script: speeds, turns, a gap that trips the watchdog.
void script(Rig& rig) {
  for (int i = 0; i < 3000; ++i) {
    const double t = i * kDt;
    const bool send = !(t > 12.0 && t < 15.0);
    rig.tick(0.4 * std::sin(0.3 * t) + 0.2, 0.8 * std::cos(0.5 * t), send);
  }
}

TEST(SimBaseDeterminism, SameSeedSameRunOtherSeedOtherOdometry) {
  SimSkidSteerParams p;  // the realistic defaults: all error sources on
  p.slip_rate_per_m = 0.3;
  Rig a(p), b(p);
  script(a);
  script(b);
  BaseOdometry oa, ob;
  ASSERT_TRUE(a.base.latestOdometry(oa));
  ASSERT_TRUE(b.base.latestOdometry(ob));
  EXPECT_EQ(oa.x_m, ob.x_m);
  EXPECT_EQ(oa.y_m, ob.y_m);
  EXPECT_EQ(oa.heading_rad, ob.heading_rad);
  EXPECT_EQ(a.base.truePose().x_m, b.base.truePose().x_m);
  EXPECT_EQ(a.base.slipEvents(), b.base.slipEvents());

  p.seed = 2;
  Rig c(p);
  script(c);
  BaseOdometry oc;
  ASSERT_TRUE(c.base.latestOdometry(oc));
  EXPECT_NE(oa.x_m, oc.x_m);

  // configure() again restarts the same random stream.
  ASSERT_TRUE(a.base.deactivate());
  ASSERT_TRUE(a.base.configure());
  ASSERT_TRUE(a.base.activate());
  a.clock.set(0);
  script(a);
  ASSERT_TRUE(a.base.latestOdometry(oa));
  EXPECT_EQ(oa.x_m, ob.x_m);
}

TEST(SimBaseRealtime, StepSendAndReadAllocateNothing) {
  SimSkidSteerParams p;
  p.slip_rate_per_m = 1.0;
  Rig rig(p);
  rig.run(1.0, 0.3, 0.1);  // warm-up
  {
    const vigil::test::AllocationScope probe;
    const std::vector<int> v(10, 1);  // the counter does see allocations
    EXPECT_GT(probe.count(), v.size() - v.size());
  }
  BaseOdometry odo;
  double sink = 0.0;
  const vigil::test::AllocationScope scope;
  for (int i = 0; i < 2000; ++i) {
    rig.tick(0.3 + 0.1 * std::sin(i * 0.01), 0.2, i % 3 != 0);
    if (rig.base.latestOdometry(odo)) sink += odo.x_m;
    sink += rig.base.health().count(BaseFailure::kQueueFull);
  }
  EXPECT_EQ(scope.count(), 0U);
  EXPECT_GT(sink, 0.0);
}

}  // namespace
