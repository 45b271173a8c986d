// The AgileX CAN protocol without a bus: frame encode/decode against
// protocols.md §2, and the driver's protocol state against the simulated
// base's model, frame by frame, on a manual time line.
#include <gtest/gtest.h>
#include <linux/can/error.h>

#include <array>
#include <climits>
#include <cmath>
#include <vector>

#include "allocation_counter.hpp"
#include "vigil/drivers/hw/agilex_can_base.hpp"
#include "vigil/drivers/hw/agilex_protocol.hpp"
#include "vigil/rtos/clock.hpp"

namespace hw = vigil::drivers::hw;
namespace agilex = vigil::drivers::hw::agilex;
using vigil::drivers::BaseCommand;
using vigil::drivers::BaseFailure;
using vigil::drivers::BaseOdometry;
using vigil::drivers::HealthLevel;

namespace {

constexpr std::int64_t kMs = 1'000'000;

std::vector<std::uint8_t> bytes(const can_frame& frame) {
  return std::vector<std::uint8_t>(frame.data, frame.data + frame.len);
}

can_frame errorFrame(canid_t classes, std::uint8_t crtl = 0) {
  can_frame frame{};
  frame.can_id = CAN_ERR_FLAG | classes;
  frame.len = CAN_ERR_DLC;
  frame.data[1] = crtl;
  return frame;
}

// The driver's protocol state and the simulated base, wired frame for
// frame (what vcan does in the kernel tests), stepped every 10 ms.
struct Loop {
  hw::AgilexCanConfig config;
  hw::AgilexProtocolState driver{config};
  hw::SimAgilexBase base;
  std::int64_t now = 0;
  std::uint32_t commands_sent = 0;
  std::uint32_t enables_sent = 0;
  bool drop_tx = false;  // the transmit queue is full

  explicit Loop(hw::SimAgilexParams params = {}) : base(params) { driver.reset(0); }

  void step(bool commanding, const BaseCommand& command, std::int64_t dt = 10 * kMs) {
    now += dt;
    std::array<can_frame, 4> frames{};
    const std::size_t n = base.emit(now, frames);
    for (std::size_t i = 0; i < n; ++i) driver.onFrame(frames[i], now);
    can_frame out{};
    BaseCommand stamped = command;
    stamped.stamp_ns = now;
    if (driver.due(now, commanding, stamped, true, out)) {
      if (drop_tx) {
        driver.onTransmitted(false);
        return;
      }
      driver.onTransmitted(true);
      if (out.can_id == agilex::kIdMotionCommand) ++commands_sent;
      if (out.can_id == agilex::kIdControlMode) ++enables_sent;
      base.receive(out, now);
    }
  }
  void run(std::int64_t duration, bool commanding, const BaseCommand& command) {
    const std::int64_t end = now + duration;
    while (now < end) step(commanding, command);
  }
};

}  // namespace

TEST(AgilexFrames, MotionCommandMatchesTheDocExample) {
  // protocols.md §2: 0.15 m/s forward on 0x111 is 00 96 00 00 00 00 00 00.
  const can_frame frame = agilex::encodeMotionCommand(0.15, 0.0);
  EXPECT_EQ(frame.can_id, 0x111U);
  EXPECT_EQ(frame.len, 8);
  EXPECT_EQ(bytes(frame), (std::vector<std::uint8_t>{0x00, 0x96, 0, 0, 0, 0, 0, 0}));
}

TEST(AgilexFrames, SignedBigEndianAndSaturated) {
  // -0.15 m/s = -150 = 0xFF6A; 0.5 rad/s = 500 = 0x01F4.
  EXPECT_EQ(bytes(agilex::encodeMotionCommand(-0.15, 0.5)),
            (std::vector<std::uint8_t>{0xFF, 0x6A, 0x01, 0xF4, 0, 0, 0, 0}));
  EXPECT_EQ(bytes(agilex::encodeMotionCommand(100.0, -100.0)),
            (std::vector<std::uint8_t>{0x7F, 0xFF, 0x80, 0x00, 0, 0, 0, 0}));
  EXPECT_EQ(bytes(agilex::encodeMotionCommand(std::nan(""), INFINITY)),
            (std::vector<std::uint8_t>{0, 0, 0, 0, 0, 0, 0, 0}));
  agilex::MotionState decoded;
  ASSERT_TRUE(agilex::decodeMotion(agilex::encodeMotionCommand(-0.15, 0.5), decoded));
  EXPECT_DOUBLE_EQ(decoded.linear_mps, -0.15);
  EXPECT_DOUBLE_EQ(decoded.angular_radps, 0.5);
}

TEST(AgilexFrames, ControlModeSystemStateOdometry) {
  EXPECT_EQ(bytes(agilex::encodeControlMode(agilex::ControlMode::kCan)),
            (std::vector<std::uint8_t>{1, 0, 0, 0, 0, 0, 0, 0}));
  EXPECT_EQ(agilex::encodeControlMode(agilex::ControlMode::kCan).can_id, 0x421U);

  // 0x211: e-stop, CAN mode, 24.6 V = 246 = 0x00F6, undervoltage, counter 7.
  can_frame state{};
  state.can_id = 0x211;
  state.len = 8;
  const std::array<std::uint8_t, 8> raw = {1, 1, 0x00, 0xF6, 0x01, 0, 0, 7};
  std::copy(raw.begin(), raw.end(), state.data);
  agilex::SystemState decoded;
  ASSERT_TRUE(agilex::decodeSystemState(state, decoded));
  EXPECT_EQ(decoded.vehicle_state, 1);
  EXPECT_EQ(decoded.control_mode, 1);
  EXPECT_DOUBLE_EQ(decoded.battery_v, 24.6);
  EXPECT_EQ(decoded.fault_bits, agilex::kFaultUndervoltage);
  EXPECT_EQ(decoded.counter, 7);
  EXPECT_EQ(bytes(agilex::encodeSystemState(decoded)), std::vector<std::uint8_t>(raw.begin(), raw.end()));

  // 0x311: int32 left, int32 right, big-endian.
  const can_frame odometry = agilex::encodeOdometry({-2, 0x01020304});
  EXPECT_EQ(bytes(odometry), (std::vector<std::uint8_t>{0xFF, 0xFF, 0xFF, 0xFE, 1, 2, 3, 4}));
  agilex::OdometryCounts counts;
  ASSERT_TRUE(agilex::decodeOdometry(odometry, counts));
  EXPECT_EQ(counts.left_mm, -2);
  EXPECT_EQ(counts.right_mm, 0x01020304);

  can_frame short_frame = odometry;
  short_frame.len = 7;
  EXPECT_FALSE(agilex::decodeOdometry(short_frame, counts));
  short_frame.len = 4;
  EXPECT_FALSE(agilex::decodeSystemState(short_frame, decoded));
}

TEST(AgilexFrames, CounterDeltaIsWrapSafe) {
  EXPECT_EQ(agilex::counterDelta(INT32_MAX - 5, INT32_MIN + 4), 10);
  EXPECT_EQ(agilex::counterDelta(INT32_MIN + 4, INT32_MAX - 5), -10);
  EXPECT_EQ(agilex::counterDelta(100, 40), -60);
}

TEST(AgilexConfig, Validation) {
  hw::AgilexCanConfig config;
  EXPECT_TRUE(config.validate());
  config.interface = "";
  EXPECT_FALSE(config.validate());
  config.interface = "a-name-longer-than-ifnamsiz";
  EXPECT_FALSE(config.validate());
  config = {};
  config.track_width_m = 0.0;
  EXPECT_NE(config.validate().error().message.find("track_width_m"), std::string::npos);
  config = {};
  config.link_timeout_ns = 0;
  EXPECT_FALSE(config.validate());
}

TEST(AgilexProtocol, HandshakeRepeats0x421UntilCanMode) {
  hw::AgilexCanConfig config;
  hw::AgilexProtocolState state(config);
  state.reset(0);
  can_frame out{};
  ASSERT_TRUE(state.due(0, true, BaseCommand{}, false, out));
  EXPECT_EQ(out.can_id, 0x421U);
  EXPECT_EQ(out.data[0], 1);
  EXPECT_FALSE(state.due(50 * kMs, true, BaseCommand{}, false, out));  // retry period 100 ms
  ASSERT_TRUE(state.due(100 * kMs, true, BaseCommand{}, false, out));
  EXPECT_EQ(out.can_id, 0x421U);
  EXPECT_EQ(state.health().level, HealthLevel::kDegraded);  // not in CAN mode yet

  // The base answers in standby: still asking.
  agilex::SystemState standby;
  state.onFrame(agilex::encodeSystemState(standby), 150 * kMs);
  ASSERT_TRUE(state.due(200 * kMs, true, BaseCommand{}, false, out));
  EXPECT_EQ(out.can_id, 0x421U);

  agilex::SystemState can_mode;
  can_mode.control_mode = 1;
  state.onFrame(agilex::encodeSystemState(can_mode), 210 * kMs);
  ASSERT_TRUE(state.due(220 * kMs, true, BaseCommand{0, 0.2, 0.0}, true, out));
  EXPECT_EQ(out.can_id, 0x111U);
  EXPECT_EQ(bytes(out), (std::vector<std::uint8_t>{0x00, 0xC8, 0, 0, 0, 0, 0, 0}));
  EXPECT_EQ(state.health().level, HealthLevel::kOk);
}

TEST(AgilexProtocol, EnableTimeoutFailsAndKeepsTrying) {
  hw::AgilexCanConfig config;
  config.enable_timeout_ns = 300 * kMs;
  hw::AgilexProtocolState state(config);
  state.reset(0);
  can_frame out{};
  int enables = 0;
  agilex::SystemState standby;
  for (std::int64_t t = 0; t <= 1000 * kMs; t += 10 * kMs) {
    if (t % (100 * kMs) == 0) state.onFrame(agilex::encodeSystemState(standby), t);  // talks, stays standby
    if (state.due(t, true, BaseCommand{}, false, out)) ++enables;
  }
  EXPECT_TRUE(state.status().enable_failed);
  EXPECT_EQ(state.health().level, HealthLevel::kFailed);
  EXPECT_EQ(enables, 11);  // every 100 ms from 0 to 1000 ms
}

TEST(AgilexProtocol, DrivesAtFiftyHertzAndOdometryMatchesTheBase) {
  Loop loop;
  loop.run(300 * kMs, true, {});
  ASSERT_TRUE(loop.driver.status().can_mode);
  EXPECT_EQ(loop.base.mode(), agilex::ControlMode::kCan);
  const std::uint32_t before = loop.commands_sent;
  loop.run(2000 * kMs, true, BaseCommand{0, 0.4, 0.3});
  // 50 Hz: 100 commands in 2 s (±1 for the phase of the grid).
  EXPECT_NEAR(static_cast<double>(loop.commands_sent - before), 100.0, 1.0);
  ASSERT_TRUE(loop.driver.hasOdometry());
  const BaseOdometry& odometry = loop.driver.odometry();
  EXPECT_NEAR(odometry.x_m, loop.base.trueX(), 0.005);
  EXPECT_NEAR(odometry.y_m, loop.base.trueY(), 0.005);
  EXPECT_NEAR(odometry.heading_rad, loop.base.trueHeading(), 0.005);
  EXPECT_NEAR(odometry.heading_rad, 0.6, 0.02);  // 0.3 rad/s for 2 s (less one command latency)
  EXPECT_NEAR(odometry.distance_m, 0.8, 0.02);
  EXPECT_NEAR(odometry.linear_mps, 0.4, 1e-9);  // 0x221
  EXPECT_NEAR(odometry.angular_radps, 0.3, 1e-9);
  EXPECT_TRUE(odometry.motors_enabled);
  EXPECT_EQ(loop.driver.health().level, HealthLevel::kOk);
}

TEST(AgilexProtocol, OdometryAcrossTheCounterWrap) {
  hw::SimAgilexParams params;
  params.initial_left_mm = INT32_MAX - 200;
  params.initial_right_mm = INT32_MAX - 200;
  Loop loop(params);
  loop.run(300 * kMs, true, {});
  loop.run(1000 * kMs, true, BaseCommand{0, 0.5, 0.0});  // 500 mm: both counters wrap
  // The last 0x311 is up to one 20 ms period old: 10 mm at 0.5 m/s.
  EXPECT_NEAR(loop.driver.odometry().x_m, loop.base.trueX(), 0.011);
  EXPECT_GT(loop.driver.odometry().x_m, 0.45);
  EXPECT_NEAR(loop.driver.odometry().y_m, 0.0, 1e-9);
  EXPECT_EQ(loop.driver.health().count(BaseFailure::kProtocolError), 0U);
}

TEST(AgilexProtocol, BusOffStopsCommandingAndRecovers) {
  Loop loop;
  loop.run(300 * kMs, true, BaseCommand{0, 0.2, 0.0});
  ASSERT_TRUE(loop.driver.status().can_mode);
  loop.driver.onFrame(errorFrame(CAN_ERR_BUSOFF), loop.now);
  EXPECT_TRUE(loop.driver.status().bus_off);
  EXPECT_EQ(loop.driver.health().level, HealthLevel::kFailed);
  can_frame out{};
  for (int i = 1; i <= 10; ++i) {
    EXPECT_FALSE(loop.driver.due(loop.now + i * 10 * kMs, true, BaseCommand{loop.now, 0.2, 0}, true, out));
  }
  // The controller restarted (restart-ms): commands again.
  loop.driver.onFrame(errorFrame(CAN_ERR_RESTARTED), loop.now + 100 * kMs);
  EXPECT_FALSE(loop.driver.status().bus_off);
  EXPECT_TRUE(
      loop.driver.due(loop.now + 120 * kMs, true, BaseCommand{loop.now + 120 * kMs, 0.2, 0}, true, out));
  EXPECT_EQ(out.can_id, 0x111U);
  // A second bus-off, then a data frame (the bus is back without a
  // RESTARTED notice).
  loop.driver.onFrame(errorFrame(CAN_ERR_BUSOFF), loop.now + 130 * kMs);
  EXPECT_TRUE(loop.driver.status().bus_off);
  loop.now += 130 * kMs;
  loop.run(100 * kMs, true, BaseCommand{0, 0.2, 0.0});
  EXPECT_FALSE(loop.driver.status().bus_off);
  EXPECT_EQ(loop.driver.status().bus_off_events, 2U);
  EXPECT_EQ(loop.driver.status().bus_recoveries, 2U);
  EXPECT_EQ(loop.driver.health().level, HealthLevel::kOk);
}

TEST(AgilexProtocol, ControllerWarningsDegrade) {
  Loop loop;
  loop.run(300 * kMs, true, {});
  loop.driver.onFrame(errorFrame(CAN_ERR_CRTL, CAN_ERR_CRTL_TX_PASSIVE), loop.now);
  EXPECT_EQ(loop.driver.health().level, HealthLevel::kDegraded);
  loop.driver.onFrame(errorFrame(CAN_ERR_CRTL, CAN_ERR_CRTL_ACTIVE), loop.now);
  EXPECT_EQ(loop.driver.health().level, HealthLevel::kOk);
}

TEST(AgilexProtocol, LinkTimeoutWhenTheBaseFallsSilentAndRecovery) {
  Loop loop;
  loop.run(300 * kMs, true, BaseCommand{0, 0.3, 0.0});
  loop.base.setSilent(true);
  const std::int64_t silent_from = loop.now;
  while (!loop.driver.status().link_timeout && loop.now < silent_from + 2000 * kMs) {
    loop.step(true, BaseCommand{0, 0.3, 0.0});
  }
  ASSERT_TRUE(loop.driver.status().link_timeout);
  // Reported within the timeout (500 ms) plus one step.
  EXPECT_LE(loop.now - silent_from, 500 * kMs + 30 * kMs);
  EXPECT_EQ(loop.driver.health().level, HealthLevel::kFailed);
  EXPECT_EQ(loop.driver.health().count(BaseFailure::kLinkTimeout), 1U);
  // Commands during the silence are zero (no lurch when it returns).
  can_frame out{};
  ASSERT_TRUE(
      loop.driver.due(loop.now + 20 * kMs, true, BaseCommand{loop.now + 20 * kMs, 0.3, 0}, true, out));
  EXPECT_EQ(bytes(out), (std::vector<std::uint8_t>{0, 0, 0, 0, 0, 0, 0, 0}));
  loop.now += 20 * kMs;
  loop.run(500 * kMs, true, BaseCommand{0, 0.3, 0.0});
  EXPECT_EQ(loop.driver.health().count(BaseFailure::kLinkTimeout), 1U);  // counted once per onset
  loop.base.setSilent(false);
  loop.run(200 * kMs, true, BaseCommand{0, 0.3, 0.0});
  EXPECT_FALSE(loop.driver.status().link_timeout);
  EXPECT_EQ(loop.driver.health().level, HealthLevel::kOk);
  EXPECT_GT(loop.base.appliedLinearMps(), 0.29);
}

TEST(AgilexProtocol, EstopIsSurfacedCountedAndCommandsAreZero) {
  Loop loop;
  loop.run(300 * kMs, true, BaseCommand{0, 0.3, 0.0});
  loop.base.setEstop(true);
  loop.run(300 * kMs, true, BaseCommand{0, 0.3, 0.0});
  EXPECT_TRUE(loop.driver.odometry().estop);
  EXPECT_FALSE(loop.driver.odometry().motors_enabled);
  EXPECT_EQ(loop.driver.health().count(BaseFailure::kEstop), 1U);
  EXPECT_EQ(loop.driver.health().level, HealthLevel::kDegraded);
  EXPECT_EQ(loop.base.appliedLinearMps(), 0.0);
  loop.base.setEstop(false);
  loop.run(300 * kMs, true, BaseCommand{0, 0.3, 0.0});
  EXPECT_FALSE(loop.driver.odometry().estop);
  EXPECT_NEAR(loop.base.appliedLinearMps(), 0.3, 1e-9);
  loop.base.setEstop(true);
  loop.run(300 * kMs, true, BaseCommand{0, 0.3, 0.0});
  EXPECT_EQ(loop.driver.health().count(BaseFailure::kEstop), 2U);  // each press counted
}

TEST(AgilexProtocol, ErrorStateIsAStall) {
  Loop loop;
  loop.run(300 * kMs, true, {});
  loop.base.setError(true);
  loop.run(200 * kMs, true, {});
  EXPECT_TRUE(loop.driver.odometry().stalled);
  EXPECT_EQ(loop.driver.health().count(BaseFailure::kStall), 1U);
}

TEST(AgilexProtocol, FullQueueIsCountedAndDropped) {
  Loop loop;
  loop.run(300 * kMs, true, {});
  loop.drop_tx = true;
  loop.run(200 * kMs, true, BaseCommand{0, 0.3, 0.0});
  EXPECT_EQ(loop.driver.health().count(BaseFailure::kQueueFull), 10U);  // 50 Hz for 200 ms
}

TEST(AgilexProtocol, StaleCommandStopsTheBaseOnce) {
  hw::AgilexCanConfig config;
  hw::AgilexProtocolState state(config);
  state.reset(0);
  agilex::SystemState can_mode;
  can_mode.control_mode = 1;
  state.onFrame(agilex::encodeSystemState(can_mode), 0);
  can_frame out{};
  ASSERT_TRUE(state.due(10 * kMs, true, BaseCommand{10 * kMs, 0.3, 0.0}, true, out));
  EXPECT_EQ(out.data[1], 0x2C);  // 300 mm/s = 0x012C
  ASSERT_TRUE(state.due(30 * kMs, true, BaseCommand{10 * kMs, 0.3, 0.0}, false, out));
  EXPECT_EQ(bytes(out), (std::vector<std::uint8_t>{0, 0, 0, 0, 0, 0, 0, 0}));
  ASSERT_TRUE(state.due(50 * kMs, true, BaseCommand{10 * kMs, 0.3, 0.0}, false, out));
  EXPECT_EQ(state.health().count(BaseFailure::kWatchdogStop), 1U);
}

TEST(AgilexProtocol, IgnoresForeignFramesAndCountsShortOnes) {
  hw::AgilexCanConfig config;
  hw::AgilexProtocolState state(config);
  state.reset(0);
  can_frame foreign{};
  foreign.can_id = 0x123;
  foreign.len = 8;
  state.onFrame(foreign, 0);
  can_frame extended = agilex::encodeOdometry({1, 1});
  extended.can_id |= CAN_EFF_FLAG;
  state.onFrame(extended, 0);
  EXPECT_EQ(state.status().ignored_frames, 2U);
  EXPECT_FALSE(state.hasOdometry());
  can_frame short_odometry = agilex::encodeOdometry({1, 1});
  short_odometry.len = 3;
  state.onFrame(short_odometry, 0);
  EXPECT_EQ(state.health().count(BaseFailure::kProtocolError), 1U);
}

TEST(AgilexCanBase, RefusesWithoutTheInterfaceAndCountsRejectedCommands) {
  vigil::rtos::ManualClock clock(1000);
  hw::AgilexCanConfig config;
  config.interface = "vigilnone0";
  hw::AgilexCanBase base(config, clock);
  const auto configured = base.configure();
  ASSERT_FALSE(configured);
  // Either this kernel has no CAN (EAFNOSUPPORT) or no such interface.
  EXPECT_NE(configured.error().message.find("agilex vigilnone0"), std::string::npos)
      << configured.error().message;
  EXPECT_EQ(base.state(), vigil::drivers::LifecycleState::kUnconfigured);
  EXPECT_FALSE(base.send(BaseCommand{1000, 0.1, 0.0}));
  EXPECT_EQ(base.health().count(BaseFailure::kCommandRejected), 1U);
  BaseOdometry odometry;
  EXPECT_FALSE(base.latestOdometry(odometry));
  base.service(2000);  // unconfigured: nothing happens, nothing crashes
}

TEST(AgilexProtocol, SteadyStateDoesNotAllocate) {
  Loop loop;
  loop.run(300 * kMs, true, BaseCommand{0, 0.3, 0.1});
  hw::SeqlockCell<BaseOdometry> cell;
  vigil::test::AllocationScope scope;
  // One second of the io task's work: frames in, odometry, 0x111 out,
  // bus-off and back, the hand-off to the control task.
  for (int i = 0; i < 100; ++i) {
    loop.step(true, BaseCommand{0, 0.3, 0.1});
    if (i == 50) loop.driver.onFrame(errorFrame(CAN_ERR_BUSOFF), loop.now);
    if (i == 60) loop.driver.onFrame(errorFrame(CAN_ERR_RESTARTED), loop.now);
    cell.store(loop.driver.odometry());
    BaseOdometry read;
    ASSERT_TRUE(cell.load(read));
    (void)loop.driver.health();
  }
  EXPECT_EQ(scope.count(), 0U);
}
