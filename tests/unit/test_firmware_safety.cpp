// Safety first: a robot that moves stops when what it depends on goes quiet.
// The firmware's tasks in the lockstep scheduler with the simulated base and
// scripted pad: camera silence, base-link silence and the teach deadman.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "anomaly_scenes.hpp"
#include "firmware_rig.hpp"

namespace {

using vigil::app::MissionInput;
using vigil::app::MissionState;
using vigil::rtos::kNsPerMs;
using vigil::rtos::TimeNs;
using vigil::test::Rig;
namespace sim = vigil::drivers::sim;

// The cause of the last SAFE_STOP, as the event log has it.
void expectCauseLogged(const Rig& rig, const std::string& cause) {
  rig.firmware->io(rig.clock.now());  // the io task writes what is pending
  bool found = false;
  for (const auto& j : rig.events("transition"))
    if (j["to"] == "SAFE_STOP" && j["cause"] == "fault" &&
        j["detail"].get<std::string>().find(cause) != std::string::npos)
      found = true;
  EXPECT_TRUE(found) << "no SAFE_STOP with '" << cause << "' in " << rig.events_dir / "events.jsonl";
}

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
  expectCauseLogged(rig, "camera silent");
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
  expectCauseLogged(rig, "base link silent");
  // The zero command cannot get through a dead link: the base's own command
  // watchdog (ARCOS: 2 s without a command) stops it.
  rig.runFor(static_cast<TimeNs>(rig.base.commandTimeoutNs()) + 500 * kNsPerMs);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9);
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
  // The operator let go mid-drive with the stick pushed: a fault, the same
  // control period.
  EXPECT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  const auto stop = rig.safeStopTime();
  ASSERT_TRUE(stop);
  EXPECT_LE(*stop, 3000 * kNsPerMs + rig.control_period);
  rig.runFor(1000 * kNsPerMs);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9);
  expectCauseLogged(rig, "teach deadman released");
}

TEST(FirmwareSafety, LettingGoWithTheStickCentredIsAPause) {
  // The scripted operator centres the stick and lets go at the route's end:
  // teaching goes on, the teach button saves the route.
  Rig rig;
  rig.runFor(500 * kNsPerMs);
  rig.firmware->press(MissionInput::kTeachButton, rig.clock.now());
  for (int i = 0; i < 600 && !rig.pad.finished(); ++i) rig.runFor(100 * kNsPerMs);
  ASSERT_TRUE(rig.pad.finished());
  rig.runFor(1000 * kNsPerMs);
  EXPECT_EQ(rig.firmware->state(), MissionState::kTeach);
  rig.firmware->press(MissionInput::kTeachButton, rig.clock.now());
  rig.runFor(500 * kNsPerMs);
  EXPECT_EQ(rig.firmware->state(), MissionState::kIdle);
}

TEST(FirmwareSafety, UnpluggedPadMidDriveStopsWithinOneControlPeriod) {
  sim::ScriptedGamepadParams pad;
  pad.unplug_at_ns = 3000 * kNsPerMs;
  Rig rig(pad);
  rig.runFor(500 * kNsPerMs);
  rig.firmware->press(MissionInput::kTeachButton, rig.clock.now());
  rig.runFor(2500 * kNsPerMs + rig.control_period + 20 * kNsPerMs);
  EXPECT_EQ(rig.link.lastCommand().linear_mps, 0.0);
  EXPECT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  rig.runFor(1000 * kNsPerMs);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9);
  expectCauseLogged(rig, "teach deadman released");
}

TEST(FirmwareSafety, ThreeMissedControlDeadlinesInARowStopTheRobot) {
  Rig rig;
  rig.startDriving();
  // A driver stalls: every control body now takes 1.5 periods.
  const TimeNs slow_at = rig.clock.now();
  rig.control_delay_ns = rig.control_period * 3 / 2;
  rig.runFor(1000 * kNsPerMs);
  EXPECT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  const auto stop = rig.safeStopTime();
  ASSERT_TRUE(stop);
  // Three late bodies (each 1.5 periods, the next release skipped), then the
  // safety task's next release.
  EXPECT_LE(*stop - slow_at, 3 * 2 * rig.control_period + 20 * kNsPerMs);
  rig.runFor(1000 * kNsPerMs);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9);
  expectCauseLogged(rig, "control missed 3 deadlines in a row");
  // Back on time: the fault clears, a button leaves SAFE_STOP.
  rig.control_delay_ns = 0;
  rig.runFor(500 * kNsPerMs);
  EXPECT_EQ(rig.firmware->controlMissesInRow(), 0);
  rig.firmware->press(MissionInput::kResetButton, rig.clock.now());
  EXPECT_EQ(rig.firmware->state(), MissionState::kIdle);
}

TEST(FirmwareSafety, PatrolRefusesWithoutARouteAndSaysWhy) {
  Rig rig;
  rig.runFor(500 * kNsPerMs);
  rig.firmware->press(MissionInput::kPatrolButton, rig.clock.now());
  EXPECT_EQ(rig.firmware->state(), MissionState::kIdle);
  EXPECT_NE(rig.firmware->patrolRefusal().find("route.vgr"), std::string::npos)
      << "[" << rig.firmware->patrolRefusal() << "]";
  // ... in the event log, and with the fault lamp flickering for 2 s.
  rig.runFor(2500 * kNsPerMs);
  const auto refused = rig.events("refused");
  ASSERT_EQ(refused.size(), 1u);
  EXPECT_NE(refused[0]["detail"].get<std::string>().find("route.vgr"), std::string::npos);
  EXPECT_GE(rig.outputs.activations(vigil::drivers::GpioOutput::kFaultLamp), 4);
  EXPECT_FALSE(rig.outputs.get(vigil::drivers::GpioOutput::kFaultLamp));
}

TEST(FirmwareSafety, EstopStopsTheRobot) {
  Rig rig;
  rig.startDriving();
  rig.base.setEstop(true);
  rig.runFor(200 * kNsPerMs);
  EXPECT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9);
  expectCauseLogged(rig, "e-stop");
}

// A scene that changes along the line (a new texture every 0.5 m), so that
// the patrol localises; `covered` blacks the lens out (frames still come).
struct StripedScene {
  std::vector<cv::Mat> textures;
  bool covered = false;
  StripedScene() {
    for (unsigned i = 0; i < 16; ++i) textures.push_back(vigil::test::texture({640, 480}, 100 + i, 2.0));
  }
  void operator()(const sim::Pose2D& pose, cv::Mat& image) const {
    if (covered) {
      image.setTo(cv::Scalar::all(0));
      return;
    }
    const int k = std::clamp(static_cast<int>(pose.x_m / 0.5), 0, static_cast<int>(textures.size()) - 1);
    textures[static_cast<std::size_t>(k)].copyTo(image);
  }
};

TEST(FirmwareSafety, LostLocalisationSlowsThenStopsAndResumesOnlyWhenBackAndAsked) {
  vigil::app::SafetyParams safety;
  Rig rig({}, safety, /*anomaly_task=*/false);
  auto scene = std::make_shared<StripedScene>();
  rig.scene = [scene](const sim::Pose2D& pose, cv::Mat& image) { (*scene)(pose, image); };
  rig.runFor(500 * kNsPerMs);
  rig.firmware->press(MissionInput::kTeachButton, rig.clock.now());
  for (int i = 0; i < 600 && !rig.pad.finished(); ++i) rig.runFor(100 * kNsPerMs);
  rig.firmware->press(MissionInput::kTeachButton, rig.clock.now());
  rig.runFor(1000 * kNsPerMs);
  ASSERT_EQ(rig.firmware->state(), MissionState::kIdle);

  // Back to the start, patrol.
  rig.base.carryTo({0.0, 0.0, 0.0});
  rig.runFor(500 * kNsPerMs);
  rig.firmware->press(MissionInput::kPatrolButton, rig.clock.now());
  ASSERT_EQ(rig.firmware->state(), MissionState::kPatrol) << rig.firmware->patrolRefusal();
  rig.runFor(3000 * kNsPerMs);
  ASSERT_GE(rig.firmware->status().navigation.confidence_mass, safety.confidence_floor);
  const double cruise = rig.firmware->status().command_linear_mps;
  ASSERT_GT(cruise, 0.05);

  // The lens is covered: no observation, the posterior spreads out.
  scene->covered = true;
  std::optional<TimeNs> low_since;
  double slowest_while_low = cruise;
  for (int i = 0; i < 600 && rig.firmware->state() == MissionState::kPatrol; ++i) {
    rig.runFor(20 * kNsPerMs);
    const auto& st = rig.firmware->status();
    if (!low_since && st.navigation.confidence_mass < safety.confidence_floor) low_since = rig.clock.now();
    if (low_since && rig.firmware->state() == MissionState::kPatrol)
      slowest_while_low = std::max(0.0, std::min(slowest_while_low, st.command_linear_mps));
  }
  ASSERT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  ASSERT_TRUE(low_since);
  const auto stop = rig.safeStopTime();
  ASSERT_TRUE(stop);
  // Slowed down first, stopped once below the floor for 1 s.
  EXPECT_LE(slowest_while_low, safety.confidence_slow_factor * cruise + 0.02);
  EXPECT_GE(*stop - *low_since, safety.confidence_timeout_ns - rig.control_period);
  EXPECT_LE(*stop - *low_since, safety.confidence_timeout_ns + rig.control_period + 20 * kNsPerMs);
  rig.runFor(1000 * kNsPerMs);
  EXPECT_NEAR(rig.base.trueLinearMps(), 0.0, 1e-9);
  expectCauseLogged(rig, "localisation lost");

  // Still lost: the patrol button does nothing.
  rig.firmware->press(MissionInput::kPatrolButton, rig.clock.now());
  EXPECT_EQ(rig.firmware->state(), MissionState::kSafeStop);
  // Uncovered: the localiser finds itself again (the robot did not move);
  // the patrol button resumes where it stopped, and the route is completed.
  scene->covered = false;
  rig.runFor(1500 * kNsPerMs);
  EXPECT_GE(rig.firmware->status().navigation.confidence_mass, safety.confidence_floor);
  const double resumed_at = rig.firmware->status().navigation.distance_m;
  EXPECT_GT(resumed_at, 1.0);
  rig.firmware->press(MissionInput::kPatrolButton, rig.clock.now());
  ASSERT_EQ(rig.firmware->state(), MissionState::kPatrol);
  for (int i = 0; i < 600 && rig.firmware->state() == MissionState::kPatrol; ++i) rig.runFor(100 * kNsPerMs);
  EXPECT_EQ(rig.firmware->state(), MissionState::kIdle);
  EXPECT_EQ(rig.firmware->transitions().back().cause, MissionInput::kEndOfRoute);
  EXPECT_GT(rig.base.truePose().x_m, 5.0);
}

}  // namespace
