// Safety first: a robot that moves stops when what it depends on goes quiet.
// The firmware's tasks in the lockstep scheduler with the simulated base and
// scripted pad: camera silence, base-link silence and the teach deadman.
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "test_data.hpp"
#include "vigil/app/firmware.hpp"
#include "vigil/app/sim_run.hpp"
#include "vigil/drivers/sim/scripted_gamepad.hpp"
#include "vigil/drivers/sim/sim_camera.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/rtos/lockstep_scheduler.hpp"

namespace {

using vigil::app::Firmware;
using vigil::app::MissionInput;
using vigil::app::MissionState;
using vigil::rtos::kNsPerMs;
using vigil::rtos::TimeNs;
namespace sim = vigil::drivers::sim;

// A base whose link can go silent: odometry stops arriving (cable pulled,
// controller hung) while the robot keeps whatever it was doing.
class SilenceableBase final : public vigil::drivers::BaseDriver {
 public:
  explicit SilenceableBase(sim::SimSkidSteerBase& base) : base_(&base) {}
  void setSilent(bool silent) {
    if (silent && !silent_) base_->latestOdometry(frozen_);
    silent_ = silent;
  }
  vigil::Expected<void> configure() override { return base_->configure(); }
  vigil::Expected<void> activate() override { return base_->activate(); }
  vigil::Expected<void> deactivate() override { return base_->deactivate(); }
  vigil::drivers::LifecycleState state() const override { return base_->state(); }
  bool send(const vigil::drivers::BaseCommand& c) override {
    last_command_ = c;
    return silent_ ? false : base_->send(c);
  }
  bool latestOdometry(vigil::drivers::BaseOdometry& o) const override {
    if (silent_) {
      o = frozen_;
      return true;
    }
    return base_->latestOdometry(o);
  }
  vigil::drivers::BaseHealth health() const override { return base_->health(); }
  std::int64_t commandTimeoutNs() const override { return base_->commandTimeoutNs(); }
  const vigil::drivers::BaseCommand& lastCommand() const { return last_command_; }

 private:
  sim::SimSkidSteerBase* base_;
  vigil::drivers::BaseOdometry frozen_{};
  vigil::drivers::BaseCommand last_command_{};
  bool silent_ = false;
};

struct Rig {
  explicit Rig(sim::ScriptedGamepadParams pad_params = {})
      : base(sim::SimSkidSteerParams::ideal(), clock),
        link(base),
        pad({{0.0, 0.0, 0.0}, {6.0, 0.0, 0.0}}, vigil::drivers::TeleopMapping{}, pad_params),
        camera([this](TimeNs, cv::Mat& image) { texture.copyTo(image); }, clock, "test camera"),
        scheduler(clock) {
    texture.create(480, 640, CV_8UC3);
    cv::randu(texture, 0, 255);
    EXPECT_TRUE(base.configure());
    EXPECT_TRUE(base.activate());
    EXPECT_TRUE(pad.configure());
    EXPECT_TRUE(pad.activate());
    vigil::app::FirmwareParams params;
    params.camera = vigil::app::simulatedCamera();
    params.route_file =
        vigil::test::scratchDir(::testing::UnitTest::GetInstance()->current_test_info()->name()) /
        "route.vgr";
    auto fw = Firmware::create(params, {&camera, &link, &pad});
    EXPECT_TRUE(fw) << (fw ? "" : fw.error().message);
    firmware = std::move(*fw);
    scheduler.add({"world", 100, 10 * kNsPerMs, 0}, [this](TimeNs now) {
      base.step(0.01);
      pad.update(base.truePose(), now);
    });
    scheduler.add({"control", 90, control_period, 0}, [this](TimeNs now) { firmware->control(now); });
    scheduler.add({"safety", 80, 20 * kNsPerMs, 0}, [this](TimeNs now) { firmware->safety(now); });
    scheduler.add({"io", 50, 50 * kNsPerMs, 0}, [this](TimeNs now) { firmware->io(now); });
  }
  void runFor(TimeNs dt) { scheduler.runUntil(clock.now() + dt); }
  // Teach for a while: the robot is driving.
  void startDriving() {
    runFor(500 * kNsPerMs);
    firmware->press(MissionInput::kTeachButton, clock.now());
    ASSERT_EQ(firmware->state(), MissionState::kTeach);
    runFor(3000 * kNsPerMs);
    ASSERT_GT(base.trueLinearMps(), 0.1) << "the scripted operator drives";
  }
  std::optional<TimeNs> safeStopTime() const {
    for (const auto& t : firmware->transitions())
      if (t.to == MissionState::kSafeStop) return t.stamp_ns;
    return std::nullopt;
  }

  const TimeNs control_period = 66'666'667;  // 15 Hz
  std::filesystem::path route_file;
  vigil::rtos::ManualClock clock{0};
  sim::SimSkidSteerBase base;
  SilenceableBase link;
  sim::ScriptedGamepad pad;
  cv::Mat texture;
  sim::SimCamera camera;
  vigil::rtos::LockstepScheduler scheduler;
  std::unique_ptr<Firmware> firmware;
};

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
