#include "vigil/app/sim_hardware.hpp"

#include <cmath>
#include <utility>
#include <variant>
#include <vector>

#include "vigil/app/sim_anomaly_score.hpp"
#include "vigil/app/sim_run.hpp"

namespace vigil::app {

namespace {
using drivers::GpioButton;
using drivers::sim::Pose2D;
constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr std::int64_t kOperatorPeriodNs = 100'000'000;  // a person looks every 100 ms
}  // namespace

std::string_view toString(OperatorPhase phase) {
  switch (phase) {
    case OperatorPhase::kWaiting:
      return "waiting";
    case OperatorPhase::kTeaching:
      return "teaching";
    case OperatorPhase::kSaving:
      return "saving";
    case OperatorPhase::kCarrying:
      return "carrying";
    case OperatorPhase::kPatrolling:
      return "patrolling";
    case OperatorPhase::kDone:
      return "done";
  }
  return "?";
}

// The base, the pad and the camera as the firmware's tasks see them: each
// call takes the world's mutex (the world thread steps them).
class SimHardware::LockedBase final : public drivers::BaseDriver {
  // Defined first: its deduced return type is needed below.
  template <typename F>
  auto locked(F f) const {
    const std::lock_guard<std::mutex> lock(hw_->mutex_);
    return f();
  }

 public:
  explicit LockedBase(SimHardware& hw) : hw_(&hw) {}
  Expected<void> configure() override {
    return locked([&] { return hw_->base_.configure(); });
  }
  Expected<void> activate() override {
    return locked([&] { return hw_->base_.activate(); });
  }
  Expected<void> deactivate() override {
    return locked([&] { return hw_->base_.deactivate(); });
  }
  drivers::LifecycleState state() const override {
    return locked([&] { return hw_->base_.state(); });
  }
  bool send(const drivers::BaseCommand& c) override {
    return locked([&] { return hw_->base_.send(c); });
  }
  bool latestOdometry(drivers::BaseOdometry& o) const override {
    return locked([&] { return hw_->base_.latestOdometry(o); });
  }
  drivers::BaseHealth health() const override {
    return locked([&] { return hw_->base_.health(); });
  }
  std::int64_t commandTimeoutNs() const override { return hw_->base_.commandTimeoutNs(); }
  // The simulated base needs no servicing (BaseDriver::service()).

 private:
  SimHardware* hw_;
};

class SimHardware::LockedPad final : public drivers::Joystick {
 public:
  explicit LockedPad(SimHardware& hw) : hw_(&hw) {}
  Expected<void> configure() override { return {}; }
  Expected<void> activate() override { return {}; }
  Expected<void> deactivate() override { return {}; }
  drivers::LifecycleState state() const override {
    const std::lock_guard<std::mutex> lock(hw_->mutex_);
    return hw_->pad_->state();
  }
  bool latest(drivers::JoystickState& s) const override {
    const std::lock_guard<std::mutex> lock(hw_->mutex_);
    return hw_->pad_->latest(s);
  }

 private:
  SimHardware* hw_;
};

// A camera delivering the frame the world rendered last (a real camera
// delivers the frame it exposed last): grab() copies it, stamped with its
// render time; no new frame since the last grab is kNoFrame.
class SimHardware::LatestFrameCamera final : public drivers::Camera {
 public:
  explicit LatestFrameCamera(SimHardware& hw) : hw_(&hw) {}
  drivers::GrabStatus grab(drivers::CameraFrame& frame) override {
    const std::lock_guard<std::mutex> lock(hw_->mutex_);
    if (hw_->front_stamp_ns_ < 0 || hw_->front_sequence_ == last_sequence_)
      return drivers::GrabStatus::kNoFrame;
    hw_->front_.copyTo(frame.image);  // same size every time: no allocation after the first
    frame.capture_time_ns = hw_->front_stamp_ns_;
    frame.sequence = last_sequence_ = hw_->front_sequence_;
    return drivers::GrabStatus::kOk;
  }
  std::string describe() const override { return "sim camera (" + hw_->world_.name + ")"; }

 private:
  SimHardware* hw_;
  std::uint64_t last_sequence_ = 0;
};

Expected<std::unique_ptr<SimHardware>> SimHardware::create(const RobotConfig& config,
                                                           const rtos::Clock& clock) {
  auto world = drivers::sim::loadWorld(config.sim.world_file);
  if (!world) return makeError(world.error().message);
  if (!config.sim.route.empty()) {
    world->route_waypoints.clear();
    for (const auto& p : config.sim.route) world->route_waypoints.push_back({p[0], p[1]});
  }
  if (world->route_waypoints.size() < 2)
    return makeError(config.sim.world_file.string() + ": route has fewer than 2 waypoints");
  if (!std::holds_alternative<dsp::CatadioptricModel>(config.firmware.camera.model))
    return makeError("sim camera: the simulated world renders a catadioptric camera only");
  std::unique_ptr<SimHardware> hw(new SimHardware(config, clock, std::move(*world)));
  std::vector<Pose2D> pad_route;
  for (const auto& p : hw->world_.route_waypoints) pad_route.push_back({p.x_m, p.y_m, 0.0});
  hw->pad_ = std::make_unique<drivers::sim::ScriptedGamepad>(pad_route, config.firmware.teleop,
                                                             drivers::sim::ScriptedGamepadParams{});
  if (auto r = hw->pad_->configure(); !r) return makeError("sim gamepad: " + r.error().message);
  if (auto r = hw->pad_->activate(); !r) return makeError("sim gamepad: " + r.error().message);
  if (auto r = hw->base_.configure(); !r) return makeError("sim base: " + r.error().message);
  if (auto r = hw->base_.activate(); !r) return makeError("sim base: " + r.error().message);
  if (config.base.backend == "sim-arcos") {
    auto link = SimArcosLink::create(hw->base_, clock, config.pioneer);
    if (!link) return makeError(link.error().message);
    hw->arcos_ = std::move(*link);
    // Lockstep: the world's step waits for the pty to move the bytes (at
    // most 5 ms); on threads the tasks' own timing does.
    hw->arcos_->setLockstep(!config.realtime);
  }
  return hw;
}

namespace {
drivers::sim::SimSkidSteerParams baseParams(const RobotConfig& config, const drivers::sim::World& world) {
  drivers::sim::SimSkidSteerParams p;
  p.seed = config.sim.seed;
  p.start_pose = routeStartPose(world);
  return p;
}
}  // namespace

SimHardware::SimHardware(const RobotConfig& config, const rtos::Clock& clock, drivers::sim::World world)
    : config_(config),
      clock_(&clock),
      world_(std::move(world)),
      mirror_(std::get<dsp::CatadioptricModel>(config.firmware.camera.model)),
      base_(baseParams(config, world_), clock),
      camera_period_ns_(periodNs(config.firmware.tasks.control_hz)) {
  // Not base_.truePose(): the base takes its start pose when configured.
  route_start_ = routeStartPose(world_);
  teach_scenario_.seed = config.sim.seed;
  patrol_scenario_ = teach_scenario_;
  patrol_scenario_.suitcase = config.sim.anomalies == "suitcase" || config.sim.anomalies == "all";
  patrol_scenario_.person = config.sim.anomalies == "person" || config.sim.anomalies == "all";
  patrol_scenario_.light_gain = config.sim.lighting == "dim" ? 0.6 : 1.0;
  patrol_scenario_.lamp_off = config.sim.lighting == "lamp-off";
  const cv::Size raw(config.firmware.camera.image_width, config.firmware.camera.image_height);
  renderer_ = std::make_unique<drivers::sim::WorldRenderer>(world_, mirror_, raw, teach_scenario_);
  frame_poses_.resize(kPoseHistory);
  back_.create(raw, CV_8UC3);
  front_.create(raw, CV_8UC3);
  base_link_ = std::make_unique<LockedBase>(*this);
  pad_link_ = std::make_unique<LockedPad>(*this);
  camera_ = std::make_unique<LatestFrameCamera>(*this);
}

SimHardware::~SimHardware() = default;

FirmwareDevices SimHardware::devices() {
  FirmwareDevices d;
  d.camera = camera_.get();
  d.base = arcos_ ? static_cast<drivers::BaseDriver*>(&arcos_->base()) : base_link_.get();
  d.joystick = config_.joystick.backend == "scripted" ? pad_link_.get() : nullptr;
  d.outputs = config_.gpio.backend == "sim" ? &outputs_ : nullptr;
  d.buttons = config_.gpio.backend == "sim" ? &buttons_ : nullptr;
  return d;
}

void SimHardware::step(std::int64_t now_ns) {
  Pose2D pose;
  if (world_time_ns_ < 0) phase_since_ns_ = now_ns;  // the operator arrives with the world
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (world_time_ns_ >= 0 && now_ns > world_time_ns_)
      base_.step(static_cast<double>(now_ns - world_time_ns_) / static_cast<double>(kNsPerS));
    if (arcos_) arcos_->step(now_ns);  // the controller's cycle, after the physics
    world_time_ns_ = now_ns;
    if (driving_) pad_->update(base_.truePose(), now_ns);
    pose = base_.truePose();
  }
  if (now_ns >= next_operate_ns_) {
    next_operate_ns_ = now_ns + kOperatorPeriodNs;
    operate(now_ns);
  }
  if (now_ns >= next_frame_ns_) {
    next_frame_ns_ += camera_period_ns_;
    if (next_frame_ns_ <= now_ns) next_frame_ns_ = now_ns + camera_period_ns_;  // fell behind: no burst
    // Outside the lock: the firmware's tasks go on while the world renders.
    renderer_->renderRaw(pose, static_cast<double>(now_ns) / static_cast<double>(kNsPerS), back_);
    const std::lock_guard<std::mutex> lock(mutex_);
    std::swap(back_, front_);
    front_stamp_ns_ = now_ns;
    ++front_sequence_;
    frame_poses_[front_sequence_ % kPoseHistory] = {front_sequence_, now_ns, pose};
    frames_rendered_.fetch_add(1, std::memory_order_relaxed);
  }
}

void SimHardware::press(GpioButton button, std::int64_t now_ns) {
  buttons_.press(button, now_ns);
}

void SimHardware::operate(std::int64_t now_ns) {
  if (firmware_ == nullptr || config_.sim.operator_script == "none") return;
  const MissionState s = firmware_->state();
  const double in_phase_s = static_cast<double>(now_ns - phase_since_ns_) / 1e9;
  auto go = [&](OperatorPhase p) {
    phase_.store(p, std::memory_order_release);
    phase_since_ns_ = now_ns;
  };
  auto giveUp = [&](const std::string& why) {
    {
      const std::lock_guard<std::mutex> lock(note_mutex_);
      note_ = why;
    }
    const std::lock_guard<std::mutex> lock(mutex_);
    driving_ = false;
    go(OperatorPhase::kDone);
  };
  if (s == MissionState::kSafeStop && phase() != OperatorPhase::kDone) {
    giveUp("the robot is in SAFE_STOP: " + std::string(toString(phase())) + " abandoned");
    return;
  }
  switch (phase()) {
    case OperatorPhase::kWaiting: {
      if (in_phase_s < 1.0) return;  // frames and odometry flowing first
      std::error_code ec;
      if (std::filesystem::exists(config_.firmware.route_file, ec)) {
        // A route is there: patrol it (the robot stands at its start).
        press(GpioButton::kPatrol, now_ns);
        go(OperatorPhase::kPatrolling);
      } else {
        press(GpioButton::kTeach, now_ns);
        {
          const std::lock_guard<std::mutex> lock(mutex_);
          driving_ = true;
        }
        go(OperatorPhase::kTeaching);
      }
      return;
    }
    case OperatorPhase::kTeaching: {
      bool finished;
      {
        const std::lock_guard<std::mutex> lock(mutex_);
        finished = pad_->finished() && base_.trueLinearMps() == 0.0;
        if (finished) driving_ = false;
      }
      if (finished && in_phase_s > 1.0) {
        press(GpioButton::kTeach, now_ns);
        go(OperatorPhase::kSaving);
      } else if (in_phase_s > 900.0) {
        giveUp("the route was not driven in 900 s");
      }
      return;
    }
    case OperatorPhase::kSaving:
      if (s == MissionState::kIdle) {
        // Carried back to the start, put down 10 cm to the left and 5 deg off.
        const std::lock_guard<std::mutex> lock(mutex_);
        const double h = route_start_.heading_rad;
        base_.carryTo(
            {route_start_.x_m - 0.1 * std::sin(h), route_start_.y_m + 0.1 * std::cos(h), h + 0.087});
        renderer_->setScenario(patrol_scenario_);
        go(OperatorPhase::kCarrying);
      } else if (in_phase_s > 10.0) {
        giveUp("the route was not saved within 10 s");
      }
      return;
    case OperatorPhase::kCarrying:
      if (in_phase_s >= 1.0) {
        press(GpioButton::kPatrol, now_ns);
        go(OperatorPhase::kPatrolling);
      }
      return;
    case OperatorPhase::kPatrolling:
      if (s == MissionState::kAlarm) {
        if (!alarm_since_ns_) alarm_since_ns_ = now_ns;
        if (config_.sim.operator_reset_s >= 0.0 &&
            static_cast<double>(now_ns - *alarm_since_ns_) / 1e9 >= config_.sim.operator_reset_s) {
          press(GpioButton::kReset, now_ns);
          alarm_since_ns_.reset();
        }
        return;
      }
      alarm_since_ns_.reset();
      if (s == MissionState::kIdle && in_phase_s > 1.0)
        go(OperatorPhase::kDone);  // route completed (or refused)
      return;
    case OperatorPhase::kDone:
      return;
  }
}

SimHardware::AlarmTruth SimHardware::scoreAlarms(const std::vector<AlarmEvent>& alarms,
                                                 const dsp::PanoramaSpec& anomaly_spec) const {
  AlarmTruth truth;
  SimAnomalyScorer scorer(world_, patrol_scenario_.suitcase, patrol_scenario_.person, anomaly_spec);
  cv::Mat pano, object_mask, truth_mask;
  const cv::Mat no_detection = cv::Mat::zeros(anomaly_spec.height, anomaly_spec.width, CV_8UC1);
  for (const AlarmEvent& alarm : alarms) {
    FramePose at;
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      at = frame_poses_[alarm.frame_sequence % kPoseHistory];
    }
    if (at.sequence != alarm.frame_sequence) {
      ++truth.unscored;
      continue;
    }
    // What the camera saw of the objects at that frame: the scorer makes an
    // object visible there, then gives the alarm to the one at its bearing.
    const double t_s = static_cast<double>(at.stamp_ns) / 1e9;
    renderer_->renderPanorama(at.pose, t_s, anomaly_spec, pano, &object_mask);
    datasetTruth(object_mask, AnomalyScoreParams{}.min_visible_pixels, truth_mask);
    scorer.addFrame(t_s, at.pose, no_detection, truth_mask, AnomalyStatus{});
    scorer.addAlarm(alarm, t_s, at.pose);
  }
  truth.suitcase = scorer.alarmsFor("suitcase");
  truth.person = scorer.alarmsFor("person");
  truth.unattributed = scorer.falseAlarms();
  return truth;
}

std::string SimHardware::note() const {
  const std::lock_guard<std::mutex> lock(note_mutex_);
  return note_;
}

Pose2D SimHardware::truePose() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return base_.truePose();
}

double SimHardware::trueSpeedMps() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return base_.trueLinearMps();
}

}  // namespace vigil::app
