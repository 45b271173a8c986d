// Safety first: a robot that moves stops when what it depends on goes quiet.
// The firmware's tasks in the lockstep scheduler with the simulated base and
// scripted pad: camera silence, base-link silence and the teach deadman.
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "firmware_rig.hpp"

namespace {

using vigil::app::MissionInput;
using vigil::app::MissionState;
using vigil::rtos::kNsPerMs;
using vigil::rtos::TimeNs;
using vigil::test::Rig;
namespace sim = vigil::drivers::sim;

TEST(FirmwareSafety, SilentCameraStopsTheRobotWithin200Ms) {
  Rig rig;
  rig.startDriving();
  const TimeNs silent_at = rig.clock.now();
  rig.camera.setSilent(true);
  rig.runFor(400 * kNsPerMs);
  ASSERT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  const auto stop = rig.safeStopTime();
  ASSERT_TRUE(stop);
  // The last frame came at most one control period before the silence; the
  // safety task runs every 20 ms.
  EXPECT_LE(*stop - silent_at, 200 * kNsPerMs + 20 * kNsPerMs);
  EXPECT_NE(rig.firmware->transitions().back().detail.view().find("camera silent"), std::string::npos);
  // The teach run cut short is no route: nothing half-written is left.
  EXPECT_FALSE(std::filesystem::exists(rig.route_file));
  EXPECT_FALSE(std::filesystem::exists(vigil::app::RouteWriter::tempPathFor(rig.route_file)));
  EXPECT_EQ(rig.link.lastCommand().linear_mps, 0.0);
  EXPECT_EQ(rig.link.lastCommand().angular_radps, 0.0);
  // Buttons do nothing while the camera is still silent ...
  rig.firmware->press(MissionInput::kResetButton, rig.clock.now());
  EXPECT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  // ... and once it is back, SAFE_STOP waits for a button, then goes to IDLE.
  rig.camera.setSilent(false);
  rig.runFor(200 * kNsPerMs);
  EXPECT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  rig.firmware->press(MissionInput::kResetButton, rig.clock.now());
  EXPECT_EQ(rig.firmware->state(), MissionState::kIdle);
  rig.runFor(3000 * kNsPerMs);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9) << "IDLE does not move";
}

TEST(FirmwareSafety, SilentBaseLinkStopsTheRobotWithin300Ms) {
  Rig rig;
  rig.startDriving();
  const TimeNs silent_at = rig.clock.now();
  rig.link.setSilent(true);
  rig.runFor(600 * kNsPerMs);
  ASSERT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  const auto stop = rig.safeStopTime();
  ASSERT_TRUE(stop);
  // The last report is at most one odometry period (100 ms) old when the
  // link goes quiet.
  EXPECT_LE(*stop - silent_at, 300 * kNsPerMs + 20 * kNsPerMs);
  EXPECT_NE(rig.firmware->transitions().back().detail.view().find("base link silent"), std::string::npos);
  EXPECT_EQ(rig.link.lastCommand().linear_mps, 0.0);
}

TEST(FirmwareSafety, ReleasedDeadmanStopsWithinOneControlPeriod) {
  sim::ScriptedGamepadParams pad;
  pad.release_deadman_at_ns = 3000 * kNsPerMs;
  Rig rig(pad);
  rig.runFor(500 * kNsPerMs);
  rig.firmware->press(MissionInput::kTeachButton, rig.clock.now());
  rig.runFor(2400 * kNsPerMs);  // to t = 2.9 s
  ASSERT_GT(rig.link.lastCommand().linear_mps, 0.1);
  rig.runFor(100 * kNsPerMs + rig.control_period);
  EXPECT_EQ(rig.link.lastCommand().linear_mps, 0.0);
  EXPECT_EQ(rig.link.lastCommand().angular_radps, 0.0);
  EXPECT_GE(rig.link.lastCommand().stamp_ns, 3000 * kNsPerMs);
  EXPECT_LE(rig.link.lastCommand().stamp_ns, 3000 * kNsPerMs + rig.control_period);
  rig.runFor(2000 * kNsPerMs);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9);
  EXPECT_EQ(rig.firmware->state(), MissionState::kTeach)
      << "releasing the deadman pauses teaching, it is no fault";
}

TEST(FirmwareSafety, PatrolRefusesWithoutARouteAndSaysWhy) {
  Rig rig;
  rig.runFor(500 * kNsPerMs);
  rig.firmware->press(MissionInput::kPatrolButton, rig.clock.now());
  EXPECT_EQ(rig.firmware->state(), MissionState::kIdle);
  EXPECT_NE(rig.firmware->patrolRefusal().find("route.vgr"), std::string::npos)
      << "[" << rig.firmware->patrolRefusal() << "]";
}

}  // namespace
