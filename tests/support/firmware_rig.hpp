#pragma once
// A firmware test rig: the real tasks in the lockstep scheduler with
// simulated devices, for the safety and anomaly-task tests.
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "test_data.hpp"
#include "vigil/app/firmware.hpp"
#include "vigil/app/sim_run.hpp"
#include "vigil/drivers/sim/scripted_gamepad.hpp"
#include "vigil/drivers/sim/sim_camera.hpp"
#include "vigil/drivers/sim/sim_gpio.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/rtos/lockstep_scheduler.hpp"

namespace vigil::test {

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

// The firmware's tasks (control, safety, anomaly, io) in the lockstep
// scheduler, with an ideal simulated base, the scripted pad teaching a 6 m
// straight line, a camera that shows `texture` (whatever the pose), and
// simulated GPIO outputs. Files go into the test's scratch folder.
struct Rig {
  // alarm_settle_m >= 0 replaces the alarm logic's settle_m: the camera shows
  // one texture wherever the robot is, so localisation holds for about a
  // metre of the patrol only.
  explicit Rig(sim::ScriptedGamepadParams pad_params = {}, vigil::app::SafetyParams safety = {},
               bool anomaly_task = true, double alarm_settle_m = -1.0)
      : base(sim::SimSkidSteerParams::ideal(), clock),
        link(base),
        pad({{0.0, 0.0, 0.0}, {6.0, 0.0, 0.0}}, vigil::drivers::TeleopMapping{}, pad_params),
        camera(
            [this](TimeNs, cv::Mat& image) {
              if (scene)
                scene(base.truePose(), image);
              else
                texture.copyTo(image);
            },
            clock, "test camera"),
        scheduler(clock) {
    texture.create(480, 640, CV_8UC3);
    cv::randu(texture, 0, 255);
    EXPECT_TRUE(base.configure());
    EXPECT_TRUE(base.activate());
    EXPECT_TRUE(pad.configure());
    EXPECT_TRUE(pad.activate());
    vigil::app::FirmwareParams params;
    params.camera = vigil::app::simulatedCamera();
    const std::filesystem::path dir =
        vigil::test::scratchDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    route_file = dir / "route.vgr";
    params.route_file = route_file;
    events_dir = dir / "events";
    std::filesystem::create_directories(events_dir);
    params.events_dir = events_dir;
    params.safety = safety;
    params.anomaly.enabled = anomaly_task;
    if (alarm_settle_m >= 0.0) params.anomaly.alarm.settle_m = alarm_settle_m;
    auto fw = Firmware::create(params, {&camera, &link, &pad, &outputs});
    EXPECT_TRUE(fw) << (fw ? "" : fw.error().message);
    firmware = std::move(*fw);
    scheduler.add({"world", 100, 10 * kNsPerMs, 0}, [this](TimeNs now) {
      // Physics over the time that really passed: a slow control body
      // (control_delay_ns) makes the world skip releases, not lose time.
      base.step(static_cast<double>(now - world_time_ns) / 1e9);
      world_time_ns = now;
      pad.update(base.truePose(), now);
    });
    scheduler.add({"control", 90, control_period, 0}, [this](TimeNs now) {
      if (control_delay_ns > 0) clock.advance(control_delay_ns);  // a stalled driver or a slow frame
      firmware->control(now);
      firmware->controlFinished(now, clock.now());
    });
    scheduler.add({"safety", 80, 20 * kNsPerMs, 0}, [this](TimeNs now) { firmware->safety(now); });
    scheduler.add({"anomaly", 40, control_period, control_period / 2},
                  [this](TimeNs now) { firmware->anomaly(now); });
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
  // The event log so far, one object per line; `kind` filters ("" = all).
  std::vector<nlohmann::json> events(const std::string& kind = "") const {
    std::vector<nlohmann::json> out;
    std::ifstream in(events_dir / "events.jsonl");
    for (std::string line; std::getline(in, line);) {
      auto j = nlohmann::json::parse(line);
      if (kind.empty() || j["kind"] == kind) out.push_back(std::move(j));
    }
    return out;
  }
  // The transitions in the event log, as "FROM>TO".
  std::vector<std::string> loggedTransitions() const {
    std::vector<std::string> out;
    for (const auto& j : events("transition"))
      out.push_back(j["from"].get<std::string>() + ">" + j["to"].get<std::string>());
    return out;
  }
  std::optional<TimeNs> safeStopTime() const {
    for (const auto& t : firmware->transitions())
      if (t.to == MissionState::kSafeStop) return t.stamp_ns;
    return std::nullopt;
  }

  const TimeNs control_period = 66'666'667;  // 15 Hz
  TimeNs control_delay_ns = 0;               // each control body takes this long (lockstep time)
  TimeNs world_time_ns = 0;                  // the world's physics has run up to here
  std::filesystem::path route_file;
  std::filesystem::path events_dir;
  sim::SimGpioOutputs outputs;
  vigil::rtos::ManualClock clock{0};
  sim::SimSkidSteerBase base;
  SilenceableBase link;
  sim::ScriptedGamepad pad;
  cv::Mat texture;
  // When set, what the camera sees from the robot's true pose (else `texture`).
  std::function<void(const sim::Pose2D&, cv::Mat&)> scene;
  sim::SimCamera camera;
  vigil::rtos::LockstepScheduler scheduler;
  std::unique_ptr<Firmware> firmware;
};

}  // namespace vigil::test
