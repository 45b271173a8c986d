// The firmware's anomaly task end to end, small enough for the sanitizer
// build: teach a 6 m line in front of a textured scene, patrol it, put an
// object into the camera's view. One alarm: the ALARM state, an event line,
// a snapshot, lamp and siren on until the reset button; the same object
// seen on does not alarm again; nothing alarms before it appears.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "anomaly_scenes.hpp"
#include "firmware_rig.hpp"

namespace {

using vigil::app::MissionInput;
using vigil::app::MissionState;
using vigil::drivers::GpioOutput;
using vigil::rtos::kNsPerMs;
using vigil::rtos::kNsPerS;
using vigil::test::Rig;

void teachTheLine(Rig& rig) {
  rig.runFor(500 * kNsPerMs);
  rig.firmware->press(MissionInput::kTeachButton, rig.clock.now());
  ASSERT_EQ(rig.firmware->state(), MissionState::kTeach);
  for (int i = 0; i < 600 && !rig.pad.finished(); ++i) rig.runFor(100 * kNsPerMs);
  ASSERT_TRUE(rig.pad.finished());
  rig.firmware->press(MissionInput::kTeachButton, rig.clock.now());
  rig.runFor(1000 * kNsPerMs);
  ASSERT_EQ(rig.firmware->state(), MissionState::kIdle);
  ASSERT_TRUE(std::filesystem::exists(rig.route_file));
}

// A smooth scene, so that the unwarped panorama has texture to match: taught,
// then patrolled for 2 s.
void teachAndPatrolTwoSeconds(Rig& rig) {
  rig.texture = vigil::test::texture({640, 480}, 7, 2.0);
  teachTheLine(rig);
  rig.firmware->press(MissionInput::kPatrolButton, rig.clock.now());
  ASSERT_EQ(rig.firmware->state(), MissionState::kPatrol) << rig.firmware->patrolRefusal();
  rig.runFor(2 * kNsPerS);
}

int alarmLines(const Rig& rig) {
  const auto alarms = rig.events("alarm");
  for (const auto& j : alarms)
    EXPECT_TRUE(std::filesystem::exists(rig.events_dir / j["snapshot"].get<std::string>())) << j.dump();
  return static_cast<int>(alarms.size());
}

// The settling distance as it was (1 m): the rig's scene is the same
// wherever the robot is and localisation is lost after ~1.5 m of the
// patrol; the 2 m default is test_alarm's.
constexpr double kRigSettleM = 1.0;

TEST(FirmwareAnomaly, AnObjectInViewRaisesOneAlarmWithEventSnapshotLampAndSiren) {
  Rig rig({}, {}, true, kRigSettleM);
  ASSERT_NO_FATAL_FAILURE(teachAndPatrolTwoSeconds(rig));
  EXPECT_GT(rig.firmware->anomalyStatus().frames_processed, 20u);
  EXPECT_TRUE(rig.firmware->alarms().empty()) << "nothing new in view yet";
  EXPECT_FALSE(rig.outputs.get(GpioOutput::kSiren));

  // Something appears beside the robot (inside the mirror's ring).
  rig.texture = vigil::test::withBox(rig.texture, cv::Rect(400, 190, 70, 70), 11);
  // (No alarm before 1 m of the pass, then 0.5 s as a candidate: app/alarm.hpp.)
  for (int i = 0; i < 80 && rig.firmware->state() != MissionState::kAlarm; ++i) rig.runFor(100 * kNsPerMs);
  ASSERT_EQ(rig.firmware->state(), MissionState::kAlarm);
  rig.runFor(200 * kNsPerMs);  // io: outputs, the event and its snapshot
  ASSERT_EQ(rig.firmware->alarms().size(), 1u);
  EXPECT_EQ(rig.firmware->alarms()[0].methodName(), "robust");
  EXPECT_TRUE(rig.outputs.get(GpioOutput::kSiren));
  EXPECT_TRUE(rig.outputs.get(GpioOutput::kAlarmLamp));
  EXPECT_EQ(alarmLines(rig), 1);
  EXPECT_EQ(rig.loggedTransitions(),
            (std::vector<std::string>{"IDLE>TEACH", "TEACH>IDLE", "IDLE>PATROL", "PATROL>ALARM"}));

  // The operator resets: lamp and siren off, patrolling on; the same object
  // still in view raises nothing new.
  rig.firmware->press(MissionInput::kResetButton, rig.clock.now());
  EXPECT_EQ(rig.firmware->state(), MissionState::kPatrol);
  rig.runFor(2 * kNsPerS);
  EXPECT_FALSE(rig.outputs.get(GpioOutput::kSiren));
  EXPECT_FALSE(rig.outputs.get(GpioOutput::kAlarmLamp));
  EXPECT_EQ(rig.firmware->alarms().size(), 1u);
  EXPECT_EQ(rig.outputs.activations(GpioOutput::kSiren), 1);
}

TEST(FirmwareAnomaly, TwoObjectsInViewAtOnceRaiseAnAlarmEach) {
  // One filter follows one blob for as long as it is there; the second
  // target's filter (AnomalyTaskParams::targets = 2) takes the other.
  Rig rig({}, {}, true, kRigSettleM);
  ASSERT_NO_FATAL_FAILURE(teachAndPatrolTwoSeconds(rig));
  ASSERT_TRUE(rig.firmware->alarms().empty());
  // Two boxes on opposite sides of the robot, from the same frame on.
  rig.texture = vigil::test::withBox(vigil::test::withBox(rig.texture, cv::Rect(400, 190, 70, 70), 11),
                                     cv::Rect(170, 190, 70, 70), 12);
  for (int i = 0; i < 80 && rig.firmware->alarms().size() < 2; ++i) {
    rig.runFor(100 * kNsPerMs);
    if (rig.firmware->state() == MissionState::kAlarm)
      rig.firmware->press(MissionInput::kResetButton, rig.clock.now());
  }
  rig.runFor(2 * kNsPerS);
  ASSERT_EQ(rig.firmware->alarms().size(), 2u);
  const double apart = std::abs(vigil::app::azimuthDifferenceDeg(rig.firmware->alarms()[0].azimuth_deg,
                                                                 rig.firmware->alarms()[1].azimuth_deg));
  EXPECT_GT(apart, 90.0) << "one alarm per box, not two on one";
  EXPECT_EQ(alarmLines(rig), 2);
}

TEST(FirmwareAnomaly, UnknownMethodIsRefusedAtStart) {
  vigil::app::FirmwareParams params;
  params.camera = vigil::app::simulatedCamera();
  params.route_file = "/tmp/unused.vgr";
  params.anomaly.method = "magic";
  Rig rig;
  auto fw = vigil::app::Firmware::create(params, {&rig.camera, &rig.link, &rig.pad, &rig.outputs});
  ASSERT_FALSE(fw);
  EXPECT_NE(fw.error().message.find("unknown anomaly method 'magic'"), std::string::npos)
      << fw.error().message;
}

}  // namespace
