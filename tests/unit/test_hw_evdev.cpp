// The evdev gamepad's state machine fed with synthetic input_event
// sequences (protocols.md §4), and the driver's configuration paths that
// need no input device.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "vigil/drivers/hw/evdev_joystick.hpp"
#include "vigil/drivers/joystick.hpp"
#include "vigil/rtos/clock.hpp"

namespace hw = vigil::drivers::hw;
using vigil::drivers::buttonHeld;
using vigil::drivers::JoystickState;
using vigil::drivers::TeleopMapping;
using Result = hw::EvdevStateMachine::Result;

namespace {

input_event ev(std::uint16_t type, std::uint16_t code, std::int32_t value) {
  input_event event{};
  event.type = type;
  event.code = code;
  event.value = value;
  return event;
}

hw::EvdevAxisRanges padRanges() {
  hw::EvdevAxisRanges ranges{};
  ranges[0] = {true, -32768, 32767, 128};  // ABS_X
  ranges[1] = {true, -32768, 32767, 128};  // ABS_Y
  ranges[2] = {true, 0, 255, 0};           // ABS_Z (trigger)
  ranges[6] = {true, -1, 1, 0};            // ABS_HAT0X
  return ranges;
}

}  // namespace

TEST(EvdevTables, IndexOrderIsFixed) {
  EXPECT_EQ(hw::evdevAxisIndex(ABS_X), 0);
  EXPECT_EQ(hw::evdevAxisIndex(ABS_Y), 1);
  EXPECT_EQ(hw::evdevAxisIndex(ABS_RX), 3);
  EXPECT_EQ(hw::evdevAxisIndex(ABS_HAT0Y), 7);
  EXPECT_EQ(hw::evdevAxisIndex(ABS_PRESSURE), -1);
  EXPECT_EQ(hw::evdevButtonIndex(BTN_SOUTH), 0);
  EXPECT_EQ(hw::evdevButtonIndex(BTN_EAST), 1);
  EXPECT_EQ(hw::evdevButtonIndex(BTN_NORTH), 2);
  EXPECT_EQ(hw::evdevButtonIndex(BTN_WEST), 3);
  EXPECT_EQ(hw::evdevButtonIndex(BTN_TL), 4);
  EXPECT_EQ(hw::evdevButtonIndex(BTN_START), 7);
  EXPECT_EQ(hw::evdevButtonIndex(KEY_A), -1);
}

TEST(EvdevNormalise, FlippedToPlusUpAndLeft) {
  const hw::EvdevAxisRange stick{true, -32768, 32767, 128};
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(stick, -32768), 1.0F);  // full up / left
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(stick, 32767), -1.0F);
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(stick, 0), 0.0F);    // within flat
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(stick, 100), 0.0F);  // within flat
  EXPECT_NEAR(hw::normaliseEvdevAxis(stick, -16384), 0.5F, 1e-4);
  const hw::EvdevAxisRange byte_stick{true, 0, 255, 0};
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(byte_stick, 0), 1.0F);
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(byte_stick, 255), -1.0F);
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(byte_stick, 1000), -1.0F);  // beyond the range: clamped
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(hw::EvdevAxisRange{}, 5), 0.0F);
  EXPECT_FLOAT_EQ(hw::normaliseEvdevAxis(hw::EvdevAxisRange{true, 3, 3, 0}, 3), 0.0F);
}

TEST(EvdevStateMachine, SynReportCommitsAFrame) {
  hw::EvdevStateMachine machine;
  machine.setRanges(padRanges());
  machine.setConnected(true, 0);
  EXPECT_EQ(machine.feed(ev(EV_ABS, ABS_Y, -32768), 10), Result::kNone);
  EXPECT_EQ(machine.feed(ev(EV_KEY, BTN_SOUTH, 1), 10), Result::kNone);
  EXPECT_FLOAT_EQ(machine.state().axes[1], 0.0F);  // not before SYN_REPORT
  EXPECT_EQ(machine.feed(ev(EV_SYN, SYN_REPORT, 0), 20), Result::kCommitted);
  EXPECT_FLOAT_EQ(machine.state().axes[1], 1.0F);
  EXPECT_TRUE(buttonHeld(machine.state(), 0));
  EXPECT_EQ(machine.state().stamp_ns, 20);
  EXPECT_TRUE(machine.state().connected);

  // A report with nothing new keeps the stamp (time of the last change).
  EXPECT_EQ(machine.feed(ev(EV_SYN, SYN_REPORT, 0), 30), Result::kCommitted);
  EXPECT_EQ(machine.state().stamp_ns, 20);
  // Autorepeat (2) keeps it held; 0 releases.
  machine.feed(ev(EV_KEY, BTN_SOUTH, 2), 40);
  machine.feed(ev(EV_SYN, SYN_REPORT, 0), 40);
  EXPECT_TRUE(buttonHeld(machine.state(), 0));
  machine.feed(ev(EV_KEY, BTN_SOUTH, 0), 50);
  machine.feed(ev(EV_KEY, BTN_WEST, 1), 50);
  machine.feed(ev(EV_SYN, SYN_REPORT, 0), 50);
  EXPECT_FALSE(buttonHeld(machine.state(), 0));
  EXPECT_TRUE(buttonHeld(machine.state(), 3));

  // The teleop mapping on top: stick up + deadman = forward.
  TeleopMapping mapping;
  machine.feed(ev(EV_KEY, BTN_SOUTH, 1), 60);
  machine.feed(ev(EV_ABS, ABS_Y, -32768), 60);
  machine.feed(ev(EV_SYN, SYN_REPORT, 0), 60);
  const auto command = mapping.map(machine.state());
  EXPECT_TRUE(command.enabled);
  EXPECT_NEAR(command.linear_mps, 0.5, 1e-6);
}

TEST(EvdevStateMachine, SynDroppedDiscardsUntilReportThenResyncs) {
  hw::EvdevStateMachine machine;
  machine.setRanges(padRanges());
  machine.setConnected(true, 0);
  machine.feed(ev(EV_ABS, ABS_X, -32768), 10);
  machine.feed(ev(EV_SYN, SYN_REPORT, 0), 10);
  ASSERT_FLOAT_EQ(machine.state().axes[0], 1.0F);

  // A partial frame, then the kernel's buffer overflowed.
  machine.feed(ev(EV_ABS, ABS_X, 32767), 20);
  EXPECT_EQ(machine.feed(ev(EV_SYN, SYN_DROPPED, 0), 20), Result::kDropped);
  EXPECT_TRUE(machine.dropping());
  EXPECT_EQ(machine.feed(ev(EV_KEY, BTN_SOUTH, 1), 20), Result::kNone);
  EXPECT_EQ(machine.feed(ev(EV_ABS, ABS_Y, 32767), 20), Result::kNone);
  EXPECT_EQ(machine.feed(ev(EV_SYN, SYN_REPORT, 0), 30), Result::kResyncNeeded);
  // Nothing from the dropped stretch got in.
  EXPECT_FLOAT_EQ(machine.state().axes[0], 1.0F);
  EXPECT_FLOAT_EQ(machine.state().axes[1], 0.0F);
  EXPECT_FALSE(buttonHeld(machine.state(), 0));
  EXPECT_EQ(machine.droppedReports(), 1U);

  // The device's state (EVIOCGABS / EVIOCGKEY): stick down, BTN_EAST held.
  std::array<std::int32_t, vigil::drivers::kJoystickAxes> raw{};
  raw[1] = 32767;
  std::array<std::uint8_t, (KEY_MAX + 8) / 8> keys{};
  keys[BTN_EAST / 8] = static_cast<std::uint8_t>(1U << (BTN_EAST % 8));
  machine.resync(raw, keys, 40);
  EXPECT_FLOAT_EQ(machine.state().axes[0], 0.0F);
  EXPECT_FLOAT_EQ(machine.state().axes[1], -1.0F);
  EXPECT_TRUE(buttonHeld(machine.state(), 1));
  EXPECT_FALSE(buttonHeld(machine.state(), 0));
  EXPECT_EQ(machine.state().stamp_ns, 40);
  EXPECT_FALSE(machine.dropping());
  // Back to normal.
  machine.feed(ev(EV_ABS, ABS_HAT0X, -1), 50);
  EXPECT_EQ(machine.feed(ev(EV_SYN, SYN_REPORT, 0), 50), Result::kCommitted);
  EXPECT_FLOAT_EQ(machine.state().axes[6], 1.0F);  // d-pad left = +
}

TEST(EvdevStateMachine, UnknownEventsAreIgnored) {
  hw::EvdevStateMachine machine;
  machine.setRanges(padRanges());
  machine.setConnected(true, 0);
  machine.feed(ev(EV_MSC, MSC_SCAN, 1234), 1);
  machine.feed(ev(EV_KEY, KEY_A, 1), 1);
  machine.feed(ev(EV_ABS, ABS_PRESSURE, 9), 1);
  machine.feed(ev(EV_ABS, ABS_RX, 9), 1);  // mapped, but the pad has no such axis: 0
  machine.feed(ev(EV_SYN, SYN_REPORT, 0), 1);
  EXPECT_EQ(machine.state().buttons, 0U);
  EXPECT_EQ(machine.state().axes, (std::array<float, vigil::drivers::kJoystickAxes>{}));
  EXPECT_EQ(machine.ignoredEvents(), 3U);
}

TEST(EvdevStateMachine, DisconnectZeroesAndTheMappingStops) {
  hw::EvdevStateMachine machine;
  machine.setRanges(padRanges());
  machine.setConnected(true, 0);
  machine.feed(ev(EV_KEY, BTN_SOUTH, 1), 1);
  machine.feed(ev(EV_ABS, ABS_Y, -32768), 1);
  machine.feed(ev(EV_SYN, SYN_REPORT, 0), 1);
  TeleopMapping mapping;
  ASSERT_TRUE(mapping.map(machine.state()).enabled);
  machine.setConnected(false, 5);
  EXPECT_FALSE(machine.state().connected);
  EXPECT_EQ(machine.state().buttons, 0U);
  EXPECT_EQ(machine.state().stamp_ns, 5);
  const auto command = mapping.map(machine.state());
  EXPECT_FALSE(command.enabled);
  EXPECT_EQ(command.linear_mps, 0.0);
  EXPECT_EQ(command.angular_radps, 0.0);
}

TEST(EvdevJoystick, ConfigValidation) {
  hw::EvdevConfig config;
  EXPECT_FALSE(config.validate());  // neither path nor name
  config.name = "Xbox";
  EXPECT_TRUE(config.validate());
  config.reopen_period_ns = 0;
  EXPECT_FALSE(config.validate());
}

TEST(EvdevJoystick, AbsentPadWaitsOrFailsAsConfigured) {
  vigil::rtos::ManualClock clock(100);
  hw::EvdevConfig config;
  config.path = "/nonexistent/event7";
  {
    hw::EvdevJoystick pad(config, clock);
    ASSERT_TRUE(pad.configure());
    ASSERT_TRUE(pad.activate());
    JoystickState state;
    ASSERT_TRUE(pad.latest(state));
    EXPECT_FALSE(state.connected);
    pad.service(1'000'000'000);
    EXPECT_EQ(pad.health().open_failures, 2U);  // configure and one retry
    EXPECT_FALSE(pad.health().connected);
    ASSERT_TRUE(pad.deactivate());
    EXPECT_FALSE(pad.latest(state));  // not ACTIVE
  }
  config.required = true;
  hw::EvdevJoystick pad(config, clock);
  const auto configured = pad.configure();
  ASSERT_FALSE(configured);
  EXPECT_NE(configured.error().message.find("/nonexistent/event7"), std::string::npos);
}

TEST(EvdevJoystick, AFileIsNotAPad) {
  // A regular file opens but answers no EVIOCG* ioctl: not taken as a pad.
  char path[] = "/tmp/vigil-evdev-XXXXXX";
  const int fd = mkstemp(path);
  ASSERT_GE(fd, 0);
  input_event event{};
  ASSERT_EQ(write(fd, &event, sizeof(event)), static_cast<ssize_t>(sizeof(event)));
  close(fd);
  vigil::rtos::ManualClock clock(0);
  hw::EvdevConfig config;
  config.path = path;
  config.required = true;
  hw::EvdevJoystick pad(config, clock);
  EXPECT_FALSE(pad.configure());
  unlink(path);
}

TEST(EvdevStateMachine, FeedingDoesNotAllocate) {
  hw::EvdevStateMachine machine;
  machine.setRanges(padRanges());
  machine.setConnected(true, 0);
  hw::SeqlockCell<JoystickState> cell;
  std::array<std::int32_t, vigil::drivers::kJoystickAxes> raw{};
  std::array<std::uint8_t, (KEY_MAX + 8) / 8> keys{};
  vigil::test::AllocationScope scope;
  for (int i = 0; i < 1000; ++i) {
    machine.feed(ev(EV_ABS, ABS_Y, i * 30), i);
    machine.feed(ev(EV_KEY, BTN_SOUTH, i % 2), i);
    if (i % 100 == 7) machine.feed(ev(EV_SYN, SYN_DROPPED, 0), i);
    if (machine.feed(ev(EV_SYN, SYN_REPORT, 0), i) == Result::kResyncNeeded) machine.resync(raw, keys, i);
    cell.store(machine.state());
  }
  EXPECT_EQ(scope.count(), 0U);
}
