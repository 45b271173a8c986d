// The Pioneer driver (PioneerBase) against the ARCOS controller simulator
// over a real pseudo-terminal: handshake, odometry, a commanded drive, the
// faults of issue 6 (corrupted bytes, a wrong checksum, a truncated packet,
// a silent link, an unplugged adapter), reconnect, the controller's 2 s
// watchdog, e-stop and stall, STOP + CLOSE at shutdown, no heap allocation
// on the periodic path.
#include <fcntl.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <numbers>
#include <string>
#include <thread>

#include "allocation_counter.hpp"
#include "vigil/drivers/hw/arcos_simulator.hpp"
#include "vigil/drivers/hw/pioneer_base.hpp"
#include "vigil/rtos/clock.hpp"

namespace {

using vigil::drivers::BaseCommand;
using vigil::drivers::BaseFailure;
using vigil::drivers::BaseOdometry;
using vigil::drivers::HealthLevel;
using vigil::drivers::hw::ArcosSimulator;
using vigil::drivers::hw::ArcosSimulatorParams;
using vigil::drivers::hw::PioneerBase;
using vigil::drivers::hw::PioneerParams;
using vigil::drivers::hw::arcos::Command;
using vigil::rtos::kNsPerMs;
using vigil::rtos::kNsPerS;

std::string linkPath(const char* name) {
  const char* tmp = std::getenv("VIGIL_TEST_TMP");
  const std::filesystem::path dir = tmp != nullptr ? tmp : std::filesystem::temp_directory_path();
  std::filesystem::create_directories(dir);
  return (dir / (std::string("pioneer-") + name + "-" + std::to_string(::getpid()))).string();
}

// A simulator and a driver on one manual clock. The world of the test
// advances in 10 ms ticks: the simulator steps every tick, the driver's
// service() every 50 ms (the firmware's io task at 20 Hz).
class PioneerRig {
 public:
  explicit PioneerRig(const char* name, PioneerParams params = {}, ArcosSimulatorParams sim_params = {})
      : sim_params_(withLink(std::move(sim_params), name)), sim(sim_params_) {
    if (auto r = sim.start(); !r) ADD_FAILURE() << r.error().message;
    params.device = sim.devicePath();
    base = std::make_unique<PioneerBase>(params, clock);
  }

  // configure() blocks in poll(): the simulator answers from a thread meanwhile.
  vigil::Expected<void> configure() {
    std::atomic<bool> done{false};
    std::thread t([&] {
      while (!done.load()) {
        sim.step(clock.now());
        std::this_thread::sleep_for(std::chrono::microseconds(500));
      }
    });
    auto r = base->configure();
    done.store(true);
    t.join();
    host_bytes_ = base->linkInfo().bytes_written;  // all read by the thread's steps
    sim_bytes_ = sim.counts().bytes_written;
    return r;
  }
  void up() {
    auto r = configure();
    ASSERT_TRUE(r) << r.error().message;
    ASSERT_TRUE(base->activate());
    run(300 * kNsPerMs);
  }

  // Advances the world by `duration`, the driver serviced unless `hung`.
  void run(std::int64_t duration, const BaseCommand* command = nullptr, bool service = true) {
    const std::int64_t end = clock.now() + duration;
    while (clock.now() < end) {
      clock.advance(10 * kNsPerMs);
      const std::int64_t now = clock.now();
      // Simulated time does not wait for the kernel: what one end wrote is
      // readable at the other before the next reads (a pty moves bytes in a
      // work item; a fixed 200 us nap lost a SIP now and then under load,
      // and with it the link). Bounded: a stalled end only slows the test.
      if (base) {
        const std::uint64_t written = base->linkInfo().bytes_written;
        if (written != host_bytes_) sim.waitReceivable(static_cast<std::size_t>(written - host_bytes_), 20);
        host_bytes_ = written;
      }
      sim.step(now);
      if (sim.counts().bytes_written != sim_bytes_) sim.waitDelivered(20);
      sim_bytes_ = sim.counts().bytes_written;
      if (base && command != nullptr && now % (66 * kNsPerMs) < 10 * kNsPerMs) {
        BaseCommand c = *command;
        c.stamp_ns = now;
        base->send(c);
      }
      if (base && service && now % (50 * kNsPerMs) == 0) base->service(now);
    }
  }
  BaseOdometry odometry() const {
    BaseOdometry o;
    EXPECT_TRUE(base->latestOdometry(o));
    return o;
  }

  vigil::rtos::ManualClock clock{0};
  ArcosSimulatorParams sim_params_;
  ArcosSimulator sim;
  std::unique_ptr<PioneerBase> base;
  std::uint64_t host_bytes_ = 0;  // base's bytes_written at the last step
  std::uint64_t sim_bytes_ = 0;   // the simulator's at the last step

 private:
  static ArcosSimulatorParams withLink(ArcosSimulatorParams p, const char* name) {
    p.link_path = linkPath(name);
    return p;
  }
};

}  // namespace

TEST(PioneerBase, HandshakeOverAPtyReadsTheRobotAndOpens) {
  PioneerRig rig("handshake");
  auto r = rig.configure();
  ASSERT_TRUE(r) << r.error().message;
  const auto info = rig.base->linkInfo();
  EXPECT_STREQ(info.name.data(), "Vigil-sim");
  EXPECT_STREQ(info.robot_class.data(), "Pioneer");
  EXPECT_STREQ(info.subclass.data(), "p3at-sh");
  EXPECT_EQ(info.connects, 1U);
  EXPECT_TRUE(rig.base->linked());
  rig.run(300 * kNsPerMs);
  EXPECT_TRUE(rig.sim.open());
  EXPECT_EQ(rig.sim.counts().syncs[0], 1U);
  EXPECT_EQ(rig.sim.counts().syncs[2], 1U);
  EXPECT_EQ(rig.sim.hostBaud(), 38400);  // HOSTBAUD to the configured rate
  EXPECT_EQ(rig.base->linkInfo().baud, 38400);
  EXPECT_EQ(rig.sim.counts().count(Command::kSetO), 1U);
  EXPECT_FALSE(rig.sim.motorsEnabled());  // INACTIVE: motors off
  BaseOdometry o = rig.odometry();
  EXPECT_FALSE(o.motors_enabled);
  EXPECT_EQ(o.x_m, 0.0);
  ASSERT_TRUE(rig.base->activate());
  rig.run(200 * kNsPerMs);
  EXPECT_TRUE(rig.sim.motorsEnabled());
  EXPECT_TRUE(rig.odometry().motors_enabled);
  EXPECT_EQ(rig.base->health().level, HealthLevel::kOk);
  ASSERT_TRUE(rig.base->deactivate());
  rig.run(200 * kNsPerMs);
  EXPECT_FALSE(rig.sim.motorsEnabled());
  EXPECT_FALSE(rig.base->send({rig.clock.now(), 0.1, 0.0}));  // not ACTIVE
  EXPECT_EQ(rig.base->health().count(BaseFailure::kCommandRejected), 1U);
}

TEST(PioneerBase, RestartsTheHandshakeOnAWrongEcho) {
  PioneerRig rig("wrong-echo");
  rig.sim.wrongSyncEchoNext(2);
  auto r = rig.configure();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_GE(rig.base->linkInfo().sync_restarts, 2U);
  EXPECT_TRUE(rig.base->linked());
}

TEST(PioneerBase, ConfigureFailsClearlyWhenNothingAnswers) {
  // A pty nobody serves: every baud times out.
  const int m = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(m, 0);
  ASSERT_EQ(grantpt(m), 0);
  ASSERT_EQ(unlockpt(m), 0);
  vigil::rtos::ManualClock clock(0);
  PioneerParams p;
  p.device = ptsname(m);
  p.configure_rounds = 1;
  PioneerBase base(p, clock);
  const auto t0 = std::chrono::steady_clock::now();
  auto r = base.configure();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find(p.device), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("configure"), std::string::npos) << r.error().message;
  // 5 bauds x 200 ms: the bound only proves that it gives up (a hang would
  // never return); loose, since a loaded machine stretches the waits.
  EXPECT_GE(s, 0.9);
  EXPECT_LT(s, 30.0);
  EXPECT_EQ(base.health().level, HealthLevel::kFailed);
  ::close(m);
  PioneerParams missing;
  missing.device = "/nonexistent/ttyUSB9";
  PioneerBase absent(missing, clock);
  auto a = absent.configure();
  ASSERT_FALSE(a);
  EXPECT_NE(a.error().message.find("/nonexistent/ttyUSB9"), std::string::npos);
}

TEST(PioneerBase, CommandedDriveIntegratesToTheExpectedPose) {
  for (const bool vel2 : {false, true}) {
    SCOPED_TRACE(vel2 ? "VEL2" : "VEL + RVEL");
    PioneerParams p;
    p.use_vel2 = vel2;
    PioneerRig rig(vel2 ? "drive-vel2" : "drive", p);
    rig.up();
    // 0.4 m/s for 5 s, then stop: ramps of 0.3 m/s^2 (1.33 s) up and down
    // -> 0.4 * 5 - 0.4 * 1.33 / 2 + 0.4 * 1.33 / 2 = 2.0 m (the command's
    // trip delays start and stop alike).
    const BaseCommand forward{0, 0.4, 0.0};
    rig.run(5 * kNsPerS, &forward);
    const BaseCommand stop{0, 0.0, 0.0};
    rig.run(2 * kNsPerS, &stop);
    BaseOdometry o = rig.odometry();
    EXPECT_NEAR(o.x_m, 2.0, 0.03);
    EXPECT_NEAR(o.y_m, 0.0, 0.002);
    EXPECT_NEAR(o.heading_rad, 0.0, 0.002);
    EXPECT_NEAR(o.distance_m, o.x_m, 0.002);
    EXPECT_NEAR(o.x_m, rig.sim.plantState().x_m, 0.002);  // the driver reads what the controller counted
    // A half turn at 0.5 rad/s (~6.3 s plus the ramps), then straight on:
    // the heading goes past pi without a jump.
    const BaseCommand turn{0, 0.0, 0.5};
    rig.run(static_cast<std::int64_t>(6.6 * 1e9), &turn);
    rig.run(2 * kNsPerS, &stop);
    o = rig.odometry();
    const double plant_th = rig.sim.plantState().heading_rad;
    EXPECT_GT(plant_th, 3.0);
    EXPECT_NEAR(o.heading_rad, plant_th, 0.003);  // 4096 units per turn: 1.5 mrad
    EXPECT_NEAR(o.x_m, rig.sim.plantState().x_m, 0.002);
    EXPECT_FALSE(o.stalled);
    EXPECT_EQ(rig.base->health().count(BaseFailure::kProtocolError), 0U);
    EXPECT_EQ(rig.base->health().count(BaseFailure::kLinkTimeout), 0U);
    if (vel2) {
      EXPECT_GT(rig.sim.counts().count(Command::kVel2), 50U);
      EXPECT_EQ(rig.sim.counts().count(Command::kVel), 0U);
    } else {
      EXPECT_GT(rig.sim.counts().count(Command::kVel), 50U);
      EXPECT_EQ(rig.sim.counts().count(Command::kRvel), rig.sim.counts().count(Command::kVel));
    }
  }
}

TEST(PioneerBase, ClampsToTheP3atLimits) {
  PioneerRig rig("clamp");
  rig.up();
  const BaseCommand fast{0, 5.0, 20.0};
  rig.run(500 * kNsPerMs, &fast);
  EXPECT_NEAR(rig.sim.setpointLinearMps(), 1.2, 1e-9);
  EXPECT_NEAR(rig.sim.setpointAngularRadps(), 300.0 * std::numbers::pi / 180.0, 1e-9);
  EXPECT_FALSE(rig.base->send({0, std::nan(""), 0.0}));
}

TEST(PioneerBase, CorruptedBytesWrongChecksumAndTruncatedPacketAreCountedAndSurvived) {
  PioneerRig rig("faults");
  rig.up();
  const BaseCommand forward{0, 0.2, 0.0};
  rig.run(1 * kNsPerS, &forward);
  const auto before = rig.base->linkInfo();
  const auto errors_before = rig.base->health().count(BaseFailure::kProtocolError);

  rig.sim.corruptNextBytes(12);
  rig.run(500 * kNsPerMs, &forward);
  auto after = rig.base->linkInfo();
  EXPECT_GT(after.parser.bad_checksum + after.parser.garbage_bytes + after.parser.bad_length,
            before.parser.bad_checksum + before.parser.garbage_bytes + before.parser.bad_length);
  const auto errors_corrupt = rig.base->health().count(BaseFailure::kProtocolError);
  EXPECT_GT(errors_corrupt, errors_before);

  rig.sim.wrongChecksumNext(1);
  rig.run(500 * kNsPerMs, &forward);
  EXPECT_EQ(rig.base->linkInfo().parser.bad_checksum, after.parser.bad_checksum + 1);
  const auto errors_checksum = rig.base->health().count(BaseFailure::kProtocolError);
  EXPECT_EQ(errors_checksum, errors_corrupt + 1);

  after = rig.base->linkInfo();
  rig.sim.truncateNextPacket();
  rig.run(500 * kNsPerMs, &forward);
  // The cut SIP is one bad frame; the SIP after it is found again.
  EXPECT_EQ(rig.base->linkInfo().parser.bad_checksum, after.parser.bad_checksum + 1);
  EXPECT_GT(rig.base->health().count(BaseFailure::kProtocolError), errors_checksum);

  // Survived: still linked, odometry fresh and advancing, SIPs lost = the bad ones only.
  const std::uint64_t sips = rig.base->linkInfo().sips;
  rig.run(1 * kNsPerS, &forward);
  EXPECT_TRUE(rig.base->linked());
  EXPECT_GE(rig.base->linkInfo().sips, sips + 9);
  const BaseOdometry o = rig.odometry();
  EXPECT_GE(o.stamp_ns, rig.clock.now() - 150 * kNsPerMs);
  EXPECT_NEAR(o.x_m, rig.sim.plantState().x_m, 0.03);
  EXPECT_EQ(rig.base->health().count(BaseFailure::kLinkTimeout), 0U);
  EXPECT_EQ(rig.base->health().level, HealthLevel::kOk);
}

TEST(PioneerBase, SilentLinkTimesOutThenReconnects) {
  PioneerParams p;
  p.link_timeout_ns = 500 * kNsPerMs;
  PioneerRig rig("silent", p);
  rig.up();
  const BaseCommand forward{0, 0.2, 0.0};
  rig.run(1 * kNsPerS, &forward);
  const std::int64_t silent_from = rig.clock.now();
  rig.sim.goSilent(silent_from, 3 * kNsPerS);
  // Reported within its timeout: the last SIP is at most 100 ms before the
  // silence, then 500 ms, then the next service() (50 ms).
  std::int64_t reported = -1;
  while (rig.clock.now() < silent_from + 1 * kNsPerS) {
    rig.run(10 * kNsPerMs, &forward);
    if (reported < 0 && rig.base->health().count(BaseFailure::kLinkTimeout) > 0) reported = rig.clock.now();
  }
  ASSERT_GE(reported, 0);
  EXPECT_LE(reported - silent_from, 650 * kNsPerMs);
  EXPECT_EQ(rig.base->health().level, HealthLevel::kFailed);
  EXPECT_FALSE(rig.base->linked());
  // The odometry goes stale: its stamp stops where the last SIP was.
  const BaseOdometry stale = rig.odometry();
  rig.run(1 * kNsPerS, &forward);
  EXPECT_EQ(rig.odometry().stamp_ns, stale.stamp_ns);
  EXPECT_LT(stale.stamp_ns, silent_from + 1);
  // The controller talks again (still open from before: its SIPs are a
  // wrong echo, answered with CLOSE and a new handshake).
  rig.run(4 * kNsPerS, &forward);
  EXPECT_TRUE(rig.base->linked());
  EXPECT_EQ(rig.base->linkInfo().connects, 2U);
  EXPECT_TRUE(rig.sim.motorsEnabled());  // ENABLE again: it was ACTIVE
  const BaseOdometry fresh = rig.odometry();
  EXPECT_GT(fresh.stamp_ns, rig.clock.now() - 200 * kNsPerMs);
  EXPECT_GE(fresh.x_m, stale.x_m);  // carries on, no jump back
  EXPECT_EQ(rig.base->health().level, HealthLevel::kOk);
  EXPECT_EQ(rig.base->health().count(BaseFailure::kLinkTimeout), 1U);
}

TEST(PioneerBase, UnpluggedAdapterIsReportedAndReconnectedWhenBack) {
  PioneerRig rig("unplug");
  rig.up();
  const BaseCommand forward{0, 0.3, 0.0};
  rig.run(2 * kNsPerS, &forward);
  const BaseOdometry before = rig.odometry();
  rig.sim.unplug();
  rig.run(600 * kNsPerMs, &forward);
  EXPECT_EQ(rig.base->health().count(BaseFailure::kLinkTimeout), 1U);
  EXPECT_EQ(rig.base->health().level, HealthLevel::kFailed);
  rig.run(1 * kNsPerS, &forward);  // still gone: reconnect rounds fail quietly
  ASSERT_TRUE(rig.sim.plugIn());
  rig.run(3 * kNsPerS, &forward);
  ASSERT_TRUE(rig.base->linked());
  EXPECT_EQ(rig.base->linkInfo().connects, 2U);
  EXPECT_TRUE(rig.sim.open());
  EXPECT_TRUE(rig.sim.motorsEnabled());
  // The controller lost power (counters from zero); our odometry carries on.
  const BaseOdometry after = rig.odometry();
  EXPECT_GT(after.x_m, before.x_m);
  EXPECT_GT(after.distance_m, before.distance_m);
  EXPECT_GT(rig.sim.plantState().x_m, 0.0);
}

TEST(PioneerBase, ControllerWatchdogStopsAHungHostAndResumes) {
  PioneerRig rig("watchdog");
  rig.up();
  const BaseCommand forward{0, 0.3, 0.0};
  rig.run(2 * kNsPerS, &forward);
  EXPECT_GT(rig.sim.setpointLinearMps(), 0.0);
  // The host stops talking (no service(): no command, no PULSE).
  rig.run(1500 * kNsPerMs, &forward, false);
  EXPECT_EQ(rig.sim.counts().watchdog_stops, 0U);  // not yet: about 2 s
  rig.run(1 * kNsPerS, &forward, false);
  EXPECT_EQ(rig.sim.counts().watchdog_stops, 1U);
  rig.run(1500 * kNsPerMs, nullptr, false);
  EXPECT_NEAR(rig.sim.plantState().left_mps, 0.0, 1e-9);  // decelerated to a stop
  // Commands return: it moves again.
  rig.run(1 * kNsPerS, &forward);
  EXPECT_GT(rig.sim.plantState().left_mps, 0.1);
  // PULSE alone keeps the watchdog fed while nothing is commanded.
  rig.run(4 * kNsPerS);
  EXPECT_EQ(rig.sim.counts().watchdog_stops, 1U);
  EXPECT_GT(rig.sim.counts().count(Command::kPulse), 4U);
}

TEST(PioneerBase, EstopAndStallAreSurfaced) {
  PioneerRig rig("estop");
  rig.up();
  const BaseCommand forward{0, 0.3, 0.0};
  rig.run(1 * kNsPerS, &forward);
  rig.sim.setEstop(true);
  rig.run(300 * kNsPerMs, &forward);
  BaseOdometry o = rig.odometry();
  EXPECT_TRUE(o.estop);
  EXPECT_FALSE(o.motors_enabled);
  EXPECT_EQ(rig.base->health().count(BaseFailure::kEstop), 1U);
  EXPECT_EQ(rig.base->health().level, HealthLevel::kDegraded);
  rig.sim.setEstop(false);
  rig.run(300 * kNsPerMs, &forward);
  EXPECT_FALSE(rig.odometry().estop);
  rig.sim.setStalled(true);
  rig.run(300 * kNsPerMs, &forward);
  o = rig.odometry();
  EXPECT_TRUE(o.stalled);
  EXPECT_EQ(rig.base->health().count(BaseFailure::kStall), 1U);
  rig.run(300 * kNsPerMs, &forward);
  EXPECT_EQ(rig.base->health().count(BaseFailure::kStall), 1U);  // onsets, not samples
  EXPECT_EQ(rig.base->health().count(BaseFailure::kEstop), 1U);
}

TEST(PioneerBase, ShutdownSendsStopThenClose) {
  PioneerRig rig("shutdown");
  rig.up();
  const BaseCommand forward{0, 0.3, 0.0};
  rig.run(1 * kNsPerS, &forward);
  ASSERT_TRUE(rig.sim.open());
  const auto closes = rig.sim.counts().closes;
  rig.base.reset();  // the destructor shuts down
  rig.run(50 * kNsPerMs);
  EXPECT_EQ(rig.sim.counts().count(Command::kStop), 1U);
  EXPECT_EQ(rig.sim.counts().closes, closes + 1);
  EXPECT_FALSE(rig.sim.open());
  EXPECT_FALSE(rig.sim.motorsEnabled());
}

TEST(PioneerBase, NoHeapAllocationOnThePeriodicPath) {
  PioneerRig rig("alloc");
  rig.up();
  const BaseCommand forward{0, 0.2, 0.1};
  rig.run(1 * kNsPerS, &forward);
  std::uint64_t allocations = 0;
  BaseOdometry o;
  for (int i = 0; i < 200; ++i) {
    rig.clock.advance(10 * kNsPerMs);
    const std::int64_t now = rig.clock.now();
    rig.sim.step(now);
    std::this_thread::sleep_for(std::chrono::microseconds(200));
    vigil::test::AllocationScope scope;
    rig.base->send({now, 0.2, 0.1});
    rig.base->latestOdometry(o);
    if (i % 5 == 0) rig.base->service(now);
    const auto h = rig.base->health();
    allocations += scope.count() + (h.level == HealthLevel::kOk ? 0 : 1000);
  }
  EXPECT_EQ(allocations, 0U);
  EXPECT_GT(o.x_m, 0.0);
}

TEST(PioneerBase, SonarReadingsAreToleratedAndHostBaudFollowsTheConfiguration) {
  PioneerParams p;
  p.baud = 115200;
  ArcosSimulatorParams sp;
  sp.sonars = {{0, 1500}, {3, 420}, {7, 5000}};
  PioneerRig rig("sonar", p, sp);
  rig.up();
  const BaseCommand forward{0, 0.2, 0.0};
  rig.run(1 * kNsPerS, &forward);
  EXPECT_EQ(rig.sim.hostBaud(), 115200);
  EXPECT_EQ(rig.base->linkInfo().baud, 115200);
  EXPECT_GE(rig.base->linkInfo().sips, 10U);
  EXPECT_EQ(rig.base->health().count(BaseFailure::kProtocolError), 0U);
  EXPECT_NEAR(rig.odometry().x_m, rig.sim.plantState().x_m, 0.03);
}
