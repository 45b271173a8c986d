#pragma once
// The simulated robot behind the firmware's device interfaces, for
// `vigil run` with the sim backends: the world (drivers/sim) with its
// renderer, the simulated base, the scripted pad, GPIO lamps, siren and
// buttons, and a simulated operator who presses the buttons as a person
// would: teach (driving the route with the pad), teach again to save,
// carry the robot back to the start, patrol, reset each alarm.
//
// Threads: step() is the world's task (physics, the operator, a frame
// rendered at the camera rate); the firmware's tasks call the devices from
// theirs. The shared state is behind one mutex, never held while rendering,
// so a control task's grab() waits at most for a physics step.
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/app/firmware.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/app/runtime.hpp"
#include "vigil/app/sim_arcos.hpp"
#include "vigil/drivers/sim/renderer.hpp"
#include "vigil/drivers/sim/scripted_gamepad.hpp"
#include "vigil/drivers/sim/sim_gpio.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/drivers/sim/world.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::app {

// What the simulated operator is doing.
enum class OperatorPhase : std::uint8_t {
  kWaiting,     // before the first button
  kTeaching,    // driving the route with the pad
  kSaving,      // teach pressed again, waiting for IDLE
  kCarrying,    // the robot is put back at the start
  kPatrolling,  // patrol pressed; resets alarms
  kDone,        // the route was completed (or the script gave up: see note())
};
std::string_view toString(OperatorPhase phase);

class SimHardware {
 public:
  // Fails on a bad world file or scripted-pad route. `clock` must outlive it.
  static Expected<std::unique_ptr<SimHardware>> create(const RobotConfig& config, const rtos::Clock& clock);
  ~SimHardware();

  // The devices the firmware is created with (joystick / buttons per the
  // configuration's backends).
  FirmwareDevices devices();
  // The operator needs the firmware's state; set once, before step().
  void attach(const Firmware& firmware) { firmware_ = &firmware; }

  // The world's task: physics up to now_ns, the operator, and a new frame
  // whenever a camera period has passed.
  void step(std::int64_t now_ns);

  OperatorPhase phase() const { return phase_.load(std::memory_order_acquire); }
  bool scriptDone() const { return phase() == OperatorPhase::kDone; }
  std::string note() const;  // why the script ended, if it did not complete
  drivers::sim::Pose2D truePose() const;
  double trueSpeedMps() const;
  const drivers::sim::SimGpioOutputs& outputs() const { return outputs_; }
  std::size_t framesRendered() const { return frames_rendered_.load(std::memory_order_relaxed); }

  // Which scenario object each alarm was raised on, from the renderer's
  // ground truth at the alarm's frame (the true pose it was taken from, the
  // objects' places then) — the firmware itself never knows. Call once the
  // world has stopped stepping. Alarms whose frame is older than the pose
  // history (kPoseHistory frames) count as unscored.
  using AlarmTruth = RunReport::AlarmTruth;
  AlarmTruth scoreAlarms(const std::vector<AlarmEvent>& alarms, const dsp::PanoramaSpec& anomaly_spec) const;
  static constexpr std::size_t kPoseHistory = 32768;  // 36 min at 15 Hz

 private:
  class LockedBase;
  class LockedPad;
  class LatestFrameCamera;

  SimHardware(const RobotConfig& config, const rtos::Clock& clock, drivers::sim::World world);
  void operate(std::int64_t now_ns);
  void press(drivers::GpioButton button, std::int64_t now_ns);

  RobotConfig config_;
  const rtos::Clock* clock_;
  const Firmware* firmware_ = nullptr;
  drivers::sim::World world_;
  dsp::CatadioptricModel mirror_;
  drivers::sim::Scenario teach_scenario_;
  drivers::sim::Scenario patrol_scenario_;
  std::unique_ptr<drivers::sim::WorldRenderer> renderer_;  // world thread only

  mutable std::mutex mutex_;  // guards base_, pad_, front_, arcos_'s simulator
  drivers::sim::SimSkidSteerBase base_;
  // [base] backend = "sim-arcos": base_ behind the ARCOS simulator on a pty,
  // the firmware's base is the Pioneer driver (after base_: destroyed first).
  std::unique_ptr<SimArcosLink> arcos_;
  std::unique_ptr<drivers::sim::ScriptedGamepad> pad_;
  drivers::sim::Pose2D route_start_{};
  cv::Mat back_, front_;  // rendered frame; front_ is what grab() copies
  std::int64_t front_stamp_ns_ = -1;
  std::uint64_t front_sequence_ = 0;
  std::atomic<std::size_t> frames_rendered_{0};
  // The true pose each frame was rendered from, by frame sequence (a ring
  // allocated at start: the world's task does not allocate as it runs).
  struct FramePose {
    std::uint64_t sequence = 0;
    std::int64_t stamp_ns = 0;
    drivers::sim::Pose2D pose{};
  };
  std::vector<FramePose> frame_poses_;  // guarded by mutex_

  std::unique_ptr<LockedBase> base_link_;
  std::unique_ptr<LockedPad> pad_link_;
  std::unique_ptr<LatestFrameCamera> camera_;
  drivers::sim::SimGpioOutputs outputs_;
  drivers::sim::SimGpioButtons buttons_;

  std::int64_t world_time_ns_ = -1;
  std::int64_t camera_period_ns_;
  std::int64_t next_frame_ns_ = 0;
  std::atomic<OperatorPhase> phase_{OperatorPhase::kWaiting};
  std::int64_t phase_since_ns_ = 0;
  std::int64_t next_operate_ns_ = 0;
  std::optional<std::int64_t> alarm_since_ns_;
  bool driving_ = false;
  mutable std::mutex note_mutex_;
  std::string note_;
};

}  // namespace vigil::app
