#include "vigil/app/sim_run.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "vigil/app/camera_config.hpp"
#include "vigil/app/firmware.hpp"
#include "vigil/app/route_store.hpp"
#include "vigil/app/sim_anomaly_score.hpp"
#include "vigil/app/sim_arcos.hpp"
#include "vigil/app/sim_plots.hpp"
#include "vigil/drivers/sim/renderer.hpp"
#include "vigil/drivers/sim/scripted_gamepad.hpp"
#include "vigil/drivers/sim/sim_camera.hpp"
#include "vigil/drivers/sim/sim_gpio.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/drivers/sim/world.hpp"
#include "vigil/dsp/remap.hpp"
#include "vigil/rtos/lockstep_scheduler.hpp"

#ifndef VIGIL_CONFIG_DIR
#define VIGIL_CONFIG_DIR "config"
#endif

namespace vigil::app {

namespace {

namespace fs = std::filesystem;
using drivers::sim::Pose2D;
using rtos::kNsPerMs;
using rtos::kNsPerS;
using rtos::TimeNs;

constexpr double kDegToRad = std::numbers::pi / 180.0;

// The true taught path (polyline of true positions) and queries on it.
class TruePath {
 public:
  void add(const Pose2D& p) {
    if (!points_.empty() && std::hypot(p.x_m - points_.back().x_m, p.y_m - points_.back().y_m) < 0.01) return;
    if (!points_.empty())
      cumulative_.push_back(cumulative_.back() +
                            std::hypot(p.x_m - points_.back().x_m, p.y_m - points_.back().y_m));
    else
      cumulative_.push_back(0.0);
    points_.push_back(p);
  }
  struct Closest {
    double distance_m = 0.0;
    double along_m = 0.0;
    double heading_rad = 0.0;  // path direction there
    double signed_m = 0.0;     // distance_m, + when left of the path
  };
  Closest closest(double x, double y) const {
    Closest best{std::numeric_limits<double>::infinity(), 0.0, 0.0};
    for (std::size_t i = 0; i + 1 < points_.size(); ++i) {
      const double dx = points_[i + 1].x_m - points_[i].x_m;
      const double dy = points_[i + 1].y_m - points_[i].y_m;
      const double len2 = dx * dx + dy * dy;
      const double t =
          len2 > 0.0 ? std::clamp(((x - points_[i].x_m) * dx + (y - points_[i].y_m) * dy) / len2, 0.0, 1.0)
                     : 0.0;
      const double d = std::hypot(points_[i].x_m + t * dx - x, points_[i].y_m + t * dy - y);
      if (d < best.distance_m) {
        const double h = std::atan2(dy, dx);
        const double left =
            std::cos(h) * (y - points_[i].y_m - t * dy) - std::sin(h) * (x - points_[i].x_m - t * dx);
        best = {d, cumulative_[i] + t * (cumulative_[i + 1] - cumulative_[i]), h, left >= 0.0 ? d : -d};
      }
    }
    return best;
  }
  const std::vector<Pose2D>& points() const { return points_; }
  double length() const { return cumulative_.empty() ? 0.0 : cumulative_.back(); }

 private:
  std::vector<Pose2D> points_;
  std::vector<double> cumulative_;
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(
      std::clamp(q * static_cast<double>(v.size() - 1), 0.0, static_cast<double>(v.size() - 1)));
  return v[i];
}

// The firmware talks to one base; the simulation swaps the robot under it
// between teaching and patrolling (it is carried back to the start).
class ForwardingBase final : public drivers::BaseDriver {
 public:
  void set(drivers::BaseDriver* target) { target_ = target; }
  Expected<void> configure() override { return target_->configure(); }
  Expected<void> activate() override { return target_->activate(); }
  Expected<void> deactivate() override { return target_->deactivate(); }
  drivers::LifecycleState state() const override { return target_->state(); }
  bool send(const drivers::BaseCommand& c) override { return target_->send(c); }
  bool latestOdometry(drivers::BaseOdometry& o) const override { return target_->latestOdometry(o); }
  drivers::BaseHealth health() const override { return target_->health(); }
  std::int64_t commandTimeoutNs() const override { return target_->commandTimeoutNs(); }
  void service(std::int64_t now_ns) override { target_->service(now_ns); }

 private:
  drivers::BaseDriver* target_ = nullptr;
};

struct Sample {
  double t_s;
  Pose2D truth;
  ControlStatus status;
  double travelled_m;
  TruePath::Closest closest;
};

}  // namespace

drivers::sim::Pose2D routeStartPose(const drivers::sim::World& world) {
  const auto& wp = world.route_waypoints;
  return {wp[0].x_m, wp[0].y_m, std::atan2(wp[1].y_m - wp[0].y_m, wp[1].x_m - wp[0].x_m)};
}

CameraConfig simulatedCamera() {
  CameraConfig camera;
  camera.model = dsp::CatadioptricModel{.cx_px = 320.0,
                                        .cy_px = 240.0,
                                        .r_inner_px = 45.0,
                                        .r_outer_px = 230.0,
                                        .elevation_inner_deg = -50.0,
                                        .elevation_outer_deg = 30.0,
                                        .radius_poly = {},
                                        .forward_angle_deg = 90.0,
                                        .flip = true};
  camera.image_width = 640;
  camera.image_height = 480;
  camera.panorama = {360, 64, 25.0, -45.0};
  return camera;
}

fs::path resolveWorld(const std::string& name) {
  const fs::path as_path(name);
  if (as_path.has_extension() || name.find('/') != std::string::npos) return as_path;
  const char* env = std::getenv("VIGIL_CONFIG_DIR");
  const fs::path dir = env != nullptr ? fs::path(env) : fs::path(VIGIL_CONFIG_DIR);
  return dir / "worlds" / (name + ".toml");
}

Expected<SimSummary> runSimulation(const SimOptions& opt) {
  const auto wall_start = std::chrono::steady_clock::now();
  auto world = drivers::sim::loadWorld(opt.world_file);
  if (!world) return makeError(world.error().message);
  if (world->route_waypoints.size() < 2)
    return makeError(opt.world_file.string() + ": route has fewer than 2 waypoints");
  std::error_code ec;
  const fs::path route_dir = opt.out_dir / "route";
  fs::create_directories(route_dir, ec);
  if (ec) return makeError("cannot create " + route_dir.string() + ": " + ec.message());
  if (!(opt.control_rate_hz >= 1.0 && opt.control_rate_hz <= 30.0))
    return makeError("control rate must be in [1, 30] Hz");

  // Patrol start offset, from the seed unless given.
  std::mt19937_64 rng(opt.seed * 7919 + 17);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const double lateral_m = opt.lateral_offset_m.value_or(0.3 * unit(rng));
  const double heading_deg = opt.heading_offset_deg.value_or(10.0 * unit(rng));

  const CameraConfig camera = simulatedCamera();
  const auto& mirror = std::get<dsp::CatadioptricModel>(camera.model);
  const auto& wp = world->route_waypoints;
  const Pose2D route_start = routeStartPose(*world);
  const double start_heading = route_start.heading_rad;

  rtos::ManualClock clock(0);
  drivers::sim::Scenario teach_scenario;
  teach_scenario.seed = opt.seed;
  teach_scenario.effects =
      opt.camera_effects ? drivers::sim::CameraEffects{} : drivers::sim::CameraEffects::none();
  teach_scenario.effects.auto_gain = opt.camera_effects && opt.auto_gain;
  drivers::sim::WorldRenderer renderer(*world, mirror, {camera.image_width, camera.image_height},
                                       teach_scenario);

  // The teach run's base: nominal odometry (the patrol's scale error is a
  // change since teaching: tyre wear, a different floor).
  drivers::sim::SimSkidSteerParams base_params;
  base_params.seed = opt.seed;
  base_params.encoder_scale = 1.0;
  base_params.start_pose = route_start;
  drivers::sim::SimSkidSteerBase teach_base(base_params, clock);
  if (auto r = teach_base.configure(); !r) return makeError("sim base: " + r.error().message);
  if (auto r = teach_base.activate(); !r) return makeError("sim base: " + r.error().message);
  drivers::sim::SimSkidSteerBase* robot = &teach_base;  // the robot in the world now
  ForwardingBase base_link;
  base_link.set(robot);
  // Over the serial protocol: the firmware drives the world's base through
  // PioneerBase, a pty and the ARCOS controller simulator.
  std::unique_ptr<SimArcosLink> arcos;
  if (opt.base_link == "arcos") {
    drivers::hw::PioneerParams pioneer = opt.pioneer;
    auto link = SimArcosLink::create(teach_base, clock, pioneer);
    if (!link) return makeError(link.error().message);
    arcos = std::move(*link);
    base_link.set(&arcos->base());
  } else if (opt.base_link != "direct") {
    return makeError("base link must be direct or arcos, not " + opt.base_link);
  }

  std::vector<Pose2D> pad_route;
  for (const auto& p : wp) pad_route.push_back({p.x_m, p.y_m, 0.0});
  const drivers::TeleopMapping teleop;
  drivers::sim::ScriptedGamepad pad(pad_route, teleop, {});
  if (auto r = pad.configure(); !r) return makeError("gamepad: " + r.error().message);
  if (auto r = pad.activate(); !r) return makeError("gamepad: " + r.error().message);

  // The true pose at every frame's capture, for scoring the anomaly task
  // against truth rendered where the frame was taken.
  std::vector<std::pair<TimeNs, Pose2D>> frame_poses;
  frame_poses.reserve(16384);
  drivers::sim::SimCamera sim_camera(
      [&](TimeNs now, cv::Mat& image) {
        frame_poses.emplace_back(now, robot->truePose());
        renderer.renderRaw(robot->truePose(), static_cast<double>(now) / static_cast<double>(kNsPerS), image);
      },
      clock, "sim camera (" + world->name + ")");
  auto poseAt = [&](TimeNs stamp) {
    auto it = std::lower_bound(frame_poses.begin(), frame_poses.end(), stamp,
                               [](const auto& e, TimeNs t) { return e.first < t; });
    if (it == frame_poses.end()) return robot->truePose();
    return it->second;
  };
  drivers::sim::SimGpioOutputs outputs;

  FirmwareParams params;
  params.camera = camera;
  params.selector.policy = opt.reference_policy;
  params.teleop = teleop;
  params.route_file = route_dir / "route.vgr";
  params.anomaly = opt.anomaly_params;
  params.anomaly.enabled = !opt.anomaly_method.empty();
  if (params.anomaly.enabled) params.anomaly.method = opt.anomaly_method;
  params.tasks.control_hz = opt.control_rate_hz;
  if (opt.write_files) {
    params.events_dir = opt.out_dir / "events";
    fs::remove_all(params.events_dir, ec);
    fs::create_directories(params.events_dir, ec);
    if (ec) return makeError("cannot create " + params.events_dir.string() + ": " + ec.message());
  }
  auto firmware = Firmware::create(params, {&sim_camera, &base_link, &pad, &outputs});
  if (!firmware) return makeError(firmware.error().message);
  Firmware& fw = **firmware;

  // The task table in lockstep: the world's physics first, then the
  // firmware's tasks in priority order, then telemetry.
  rtos::LockstepScheduler scheduler(clock);
  const TimeNs physics_period = 10 * kNsPerMs;
  const auto tasks = taskTable(params.tasks);
  const TaskEntry& control_task = tasks[static_cast<std::size_t>(TaskId::kControl)];
  const TaskEntry& safety_task = tasks[static_cast<std::size_t>(TaskId::kSafety)];
  const TaskEntry& anomaly_task = tasks[static_cast<std::size_t>(TaskId::kAnomaly)];
  const TaskEntry& io_task = tasks[static_cast<std::size_t>(TaskId::kIo)];
  const TimeNs control_period = control_task.period_ns;
  bool teaching_drive = false;
  std::vector<double> control_us;
  std::vector<Sample> samples;
  double travelled = 0.0;
  Pose2D last_truth = robot->truePose();
  TruePath taught;
  enum class Phase { kTeach, kPatrol } phase = Phase::kTeach;

  TimeNs patrol_start_ns = 0;
  // Scoring, dataset export and recording (patrol only) use what the anomaly
  // task worked on: its live colour panorama, the references it aligned, its
  // mask; truth is rendered at the frame's capture pose and time.
  const dsp::PanoramaSpec& anomaly_spec = fw.anomalyPanorama();
  SimAnomalyScorer scorer(*world, opt.suitcase, opt.person, anomaly_spec);
  std::vector<double> anomaly_ms;
  std::uint64_t last_scored_frame = 0;
  std::uint64_t scored_count = 0;
  double next_export_m = 0.0;
  double next_record_m = 0.0;
  int exported = 0;
  int exported_with_anomaly = 0;
  nlohmann::json dataset_meta;
  cv::Mat truth_pano, object_mask, truth_mask;
  auto writeDatasetFrame = [&](TimeNs stamp, int truth_pixels) -> Expected<void> {
    // Stems name the run, so that datasets of several runs merge by copying.
    char stem[96];
    std::snprintf(stem, sizeof stem, "%s-%llu-%04d", world->name.c_str(),
                  static_cast<unsigned long long>(opt.seed), exported);
    const fs::path dir = opt.out_dir / "dataset";
    const AnomalyStatus& st = fw.anomalyStatus();
    for (const auto& [sub, img] : {std::pair<const char*, const cv::Mat*>{"ref", &fw.anomalyReference()},
                                   {"ref2", &fw.anomalyOtherReference()},
                                   {"live", &fw.anomalyLive()},
                                   {"truth", &truth_mask}})
      if (!cv::imwrite((dir / sub / (std::string(stem) + ".png")).string(), *img))
        return makeError("cannot write " + (dir / sub / (std::string(stem) + ".png")).string());
    nlohmann::json& entry = dataset_meta["images"][stem];
    entry["environment"] = world->name;
    entry["seed"] = opt.seed;
    entry["t_s"] = static_cast<double>(stamp - patrol_start_ns) / 1e9;
    entry["route_distance_m"] = st.route_distance_m;
    entry["reference"] = st.reference;
    entry["truth_pixels"] = truth_pixels;
    entry["light_gain"] = opt.light_gain;
    entry["lamp_off"] = opt.lamp_off;
    entry["auto_gain"] = opt.auto_gain;
    ++exported;
    if (truth_pixels > 0) ++exported_with_anomaly;
    return {};
  };
  auto scoreAnomalyFrame = [&]() -> Expected<void> {
    const AnomalyStatus& st = fw.anomalyStatus();
    if (st.frames_processed == last_scored_frame || fw.anomalyLive().empty()) return {};
    last_scored_frame = st.frames_processed;
    const bool export_due = (opt.export_dataset || opt.record) && travelled >= next_export_m;
    if (!export_due && scored_count++ % static_cast<std::uint64_t>(std::max(1, opt.score_every)) != 0)
      return {};
    const Pose2D pose = poseAt(st.stamp_ns);
    const double t_s = static_cast<double>(st.stamp_ns) / 1e9;
    renderer.renderPanorama(pose, t_s, anomaly_spec, truth_pano, &object_mask);
    datasetTruth(object_mask, AnomalyScoreParams{}.min_visible_pixels, truth_mask);
    scorer.addFrame(t_s, pose, fw.anomalyMask(), truth_mask, st);
    if (!export_due) return {};
    next_export_m += opt.export_every_m;
    const int truth_pixels = cv::countNonZero(truth_mask == 255);
    if (opt.export_dataset)
      if (auto r = writeDatasetFrame(st.stamp_ns, truth_pixels); !r) return r;
    if (opt.record && travelled >= next_record_m) {
      next_record_m += 5.0;
      cv::Mat truth_bgr, mask_bgr, sheet;
      cv::cvtColor(truth_mask, truth_bgr, cv::COLOR_GRAY2BGR);
      cv::cvtColor(fw.anomalyMask(), mask_bgr, cv::COLOR_GRAY2BGR);
      cv::vconcat(std::vector<cv::Mat>{fw.anomalyLive(), fw.anomalyReference(), mask_bgr, truth_bgr}, sheet);
      char name[64];
      std::snprintf(name, sizeof name, "frame_%05.1fm.png", st.route_distance_m);
      cv::imwrite((opt.out_dir / "frames" / name).string(), sheet);
    }
    return {};
  };
  std::optional<std::string> export_error;

  scheduler.add({"world", 100, physics_period, 0}, [&](TimeNs now) {
    robot->step(static_cast<double>(physics_period) / static_cast<double>(kNsPerS));
    if (arcos) arcos->step(now);  // the controller's cycle
    if (teaching_drive) pad.update(robot->truePose(), now);
  });
  auto spec = [](const TaskEntry& t) {
    return rtos::PeriodicTaskSpec{std::string(t.name), t.priority, t.period_ns, t.phase_ns};
  };
  scheduler.add(spec(control_task), [&](TimeNs now) {
    const auto t0 = std::chrono::steady_clock::now();
    fw.control(now);
    fw.controlFinished(now, clock.now());
    control_us.push_back(
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
  });
  scheduler.add(spec(safety_task), [&](TimeNs now) { fw.safety(now); });
  // The anomaly task takes the latest frame pair, half a control period
  // after the control task offered it.
  scheduler.add(spec(anomaly_task), [&](TimeNs now) {
    const std::uint64_t before = fw.anomalyStatus().frames_processed;
    const auto t0 = std::chrono::steady_clock::now();
    fw.anomaly(now);
    if (fw.anomalyStatus().frames_processed != before)
      anomaly_ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    if (phase == Phase::kPatrol && !export_error)
      if (auto r = scoreAnomalyFrame(); !r) export_error = r.error().message;
  });
  scheduler.add(spec(io_task), [&](TimeNs now) { fw.io(now); });
  std::optional<TimeNs> alarm_since;
  scheduler.add({"telemetry", 10, control_period, 0}, [&](TimeNs now) {
    // The operator acknowledges an alarm with the reset button.
    if (fw.state() == MissionState::kAlarm) {
      if (!alarm_since) alarm_since = now;
      if (opt.operator_reset_s >= 0.0 &&
          static_cast<double>(now - *alarm_since) / 1e9 >= opt.operator_reset_s) {
        fw.press(MissionInput::kResetButton, now);
        alarm_since.reset();
      }
    } else {
      alarm_since.reset();
    }
    const Pose2D truth = robot->truePose();
    if (phase == Phase::kTeach) {
      if (fw.state() == MissionState::kTeach) taught.add(truth);
      return;
    }
    travelled += std::hypot(truth.x_m - last_truth.x_m, truth.y_m - last_truth.y_m);
    last_truth = truth;
    samples.push_back({static_cast<double>(now) / 1e9, truth, fw.status(), travelled,
                       taught.closest(truth.x_m, truth.y_m)});
  });

  // ---- Teach: the operator presses teach and drives the route with the pad.
  scheduler.runUntil(clock.now() + 500 * kNsPerMs);  // frames and odometry flowing
  fw.press(MissionInput::kTeachButton, clock.now());
  if (fw.state() != MissionState::kTeach)
    return makeError("teach did not start: " + std::string(fw.transitions().back().detail.view()));
  teaching_drive = true;
  const TimeNs teach_limit = clock.now() + 900 * kNsPerS;
  while (!pad.finished() && clock.now() < teach_limit && fw.state() == MissionState::kTeach)
    scheduler.runUntil(clock.now() + 100 * kNsPerMs);
  teaching_drive = false;
  const double teach_time_s = static_cast<double>(clock.now()) / 1e9;
  if (fw.state() != MissionState::kTeach)
    return makeError("teaching ended early: " + std::string(fw.transitions().back().detail.view()));
  if (!pad.finished()) return makeError("the scripted operator did not finish the route in 900 s");
  fw.press(MissionInput::kTeachButton, clock.now());
  const TimeNs save_limit = clock.now() + 5 * kNsPerS;
  while (fw.state() == MissionState::kTeach && clock.now() < save_limit)
    scheduler.runUntil(clock.now() + 50 * kNsPerMs);
  if (fw.state() != MissionState::kIdle || fw.transitions().back().cause != MissionInput::kRouteSaved)
    return makeError("route not saved: " + std::string(fw.transitions().back().detail.view()));
  const int references = fw.status().references_taught;

  // ---- Patrol: the robot is put back at the start, off the route by the
  // offset, with the patrol's odometry error; then the patrol button.
  const Pose2D patrol_start{route_start.x_m - lateral_m * std::sin(start_heading),
                            route_start.y_m + lateral_m * std::cos(start_heading),
                            start_heading + heading_deg * kDegToRad};
  base_params.start_pose = patrol_start;
  base_params.encoder_scale = opt.patrol_odometry_scale;
  base_params.seed = opt.seed + 1000;
  drivers::sim::SimSkidSteerBase patrol_base(base_params, clock);
  if (auto r = patrol_base.configure(); !r) return makeError("sim base: " + r.error().message);
  if (auto r = patrol_base.activate(); !r) return makeError("sim base: " + r.error().message);
  robot = &patrol_base;
  if (arcos)
    arcos->setRobot(patrol_base);  // the controller's counters carry on (the robot was carried)
  else
    base_link.set(robot);
  drivers::sim::Scenario patrol_scenario = teach_scenario;
  patrol_scenario.suitcase = opt.suitcase;
  patrol_scenario.person = opt.person;
  patrol_scenario.light_gain = opt.light_gain;
  patrol_scenario.lamp_off = opt.lamp_off;
  renderer.setScenario(patrol_scenario);
  last_truth = robot->truePose();
  scheduler.runUntil(clock.now() + 500 * kNsPerMs);
  phase = Phase::kPatrol;
  patrol_start_ns = clock.now();
  if (opt.export_dataset || opt.record) {
    for (const char* sub : {"dataset/ref", "dataset/ref2", "dataset/live", "dataset/truth", "frames"}) {
      fs::create_directories(opt.out_dir / sub, ec);
      if (ec) return makeError("cannot create " + (opt.out_dir / sub).string() + ": " + ec.message());
    }
  }
  fw.press(MissionInput::kPatrolButton, clock.now());
  if (fw.state() != MissionState::kPatrol)
    return makeError("patrol refused: " + std::string(fw.patrolRefusal()));
  const TimeNs patrol_limit = clock.now() + static_cast<TimeNs>((2.0 * teach_time_s + 60.0) * 1e9);
  while ((fw.state() == MissionState::kPatrol || fw.state() == MissionState::kAlarm) &&
         clock.now() < patrol_limit)
    scheduler.runUntil(clock.now() + 100 * kNsPerMs);
  const bool completed =
      fw.state() == MissionState::kIdle && fw.transitions().back().cause == MissionInput::kEndOfRoute;
  if (export_error) return makeError(*export_error);
  if (opt.export_dataset) {
    std::ofstream(opt.out_dir / "dataset" / "meta.json") << dataset_meta.dump(1) << '\n';
  }

  // ---- Figures (docs/datasets.md "Simulated run").
  SimSummary summary;
  summary.completed = completed;
  int safe_stops = 0;
  for (const auto& t : fw.transitions()) {
    if (t.to == MissionState::kSafeStop) ++safe_stops;
    summary.events.push_back(std::to_string(static_cast<double>(t.stamp_ns) / 1e9) + " s " +
                             std::string(toString(t.from)) + " -> " + std::string(toString(t.to)) + " (" +
                             std::string(toString(t.cause)) +
                             (t.detail.view().empty() ? "" : ": " + std::string(t.detail.view())) + ")");
  }
  // Convergence: lateral < 5 cm from there on for at least 2 m travelled.
  std::optional<double> convergence;
  {
    std::optional<double> below_since;
    for (const Sample& s : samples) {
      if (s.closest.distance_m < 0.05) {
        if (!below_since) below_since = s.travelled_m;
        if (!convergence && s.travelled_m - *below_since >= 2.0) convergence = below_since;
      } else {
        below_since.reset();
        if (convergence && s.travelled_m - *convergence < 2.0) convergence.reset();
      }
    }
  }
  auto stats = [&](bool steady_only, double& lat_rms, double& lat_max, double& along_rms, double& head_rms) {
    double sl = 0, sa = 0, sh = 0;
    int n = 0;
    lat_max = 0;
    for (const Sample& s : samples) {
      if (steady_only && (!convergence || s.travelled_m < *convergence)) continue;
      if (s.status.state != MissionState::kPatrol && s.status.state != MissionState::kAlarm) continue;
      const double lat = s.closest.distance_m;
      const double along = s.status.navigation.distance_m - s.closest.along_m;
      const double theta_true =
          std::remainder(s.truth.heading_rad - s.closest.heading_rad, 2.0 * std::numbers::pi);
      const double dh =
          std::remainder(s.status.navigation.theta_delta_rad - theta_true, 2.0 * std::numbers::pi);
      sl += lat * lat;
      sa += along * along;
      sh += dh * dh;
      lat_max = std::max(lat_max, lat);
      ++n;
    }
    lat_rms = n > 0 ? std::sqrt(sl / n) : 0.0;
    along_rms = n > 0 ? std::sqrt(sa / n) : 0.0;
    head_rms = n > 0 ? std::sqrt(sh / n) / kDegToRad : 0.0;
    return n;
  };
  double lat_rms = 0, lat_max = 0, along_rms = 0, head_rms = 0;
  const int steady_n = stats(true, lat_rms, lat_max, along_rms, head_rms);
  double lat_rms_all = 0, lat_max_all = 0, along_rms_all = 0, head_rms_all = 0;
  stats(false, lat_rms_all, lat_max_all, along_rms_all, head_rms_all);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  const double sim_s = static_cast<double>(clock.now()) / 1e9;

  summary.convergence_m = convergence;
  summary.lateral_rms_m = lat_rms;
  summary.lateral_max_m = lat_max;
  summary.along_route_rms_m = along_rms;
  summary.heading_rms_deg = head_rms;
  summary.realtime_factor = wall_s > 0 ? sim_s / wall_s : 0.0;

  nlohmann::json& m = summary.metrics;
  m["world"] = world->name;
  m["seed"] = opt.seed;
  m["route_length_m"] = taught.length();
  m["references"] = references;
  m["sim_time_s"] = sim_s;
  m["wall_time_s"] = wall_s;
  m["realtime_factor"] = summary.realtime_factor;
  m["start_offset"] = {{"lateral_m", lateral_m}, {"heading_deg", heading_deg}};
  m["base_link"] = opt.base_link;
  if (arcos) {
    const drivers::hw::PioneerLinkInfo info = arcos->base().linkInfo();
    const drivers::BaseHealth health = arcos->base().health();
    m["arcos"] = {{"sips", info.sips},
                  {"connects", info.connects},
                  {"bad_checksum", info.parser.bad_checksum},
                  {"garbage_bytes", info.parser.garbage_bytes},
                  {"link_timeouts", health.count(drivers::BaseFailure::kLinkTimeout)},
                  {"protocol_errors", health.count(drivers::BaseFailure::kProtocolError)},
                  {"controller_packets", arcos->simulator().counts().packets},
                  {"controller_watchdog_stops", arcos->simulator().counts().watchdog_stops},
                  {"use_vel2", opt.pioneer.use_vel2}};
  }
  auto& rf = m["route_following"];
  rf["completed"] = completed;
  rf["convergence_m"] = convergence ? nlohmann::json(*convergence) : nlohmann::json(nullptr);
  const bool steady = steady_n > 0;
  rf["lateral_rms_m"] = steady ? nlohmann::json(lat_rms) : nlohmann::json(nullptr);
  rf["lateral_max_m"] = steady ? nlohmann::json(lat_max) : nlohmann::json(nullptr);
  rf["along_route_rms_m"] = steady ? nlohmann::json(along_rms) : nlohmann::json(nullptr);
  rf["heading_rms_deg"] = steady ? nlohmann::json(head_rms) : nlohmann::json(nullptr);
  rf["lateral_rms_m_all"] = lat_rms_all;
  rf["lateral_max_m_all"] = lat_max_all;
  rf["along_route_rms_m_all"] = along_rms_all;
  rf["heading_rms_deg_all"] = head_rms_all;
  rf["safe_stops"] = safe_stops;
  int misses = 0;
  for (double us : control_us)
    if (us * 1e3 > static_cast<double>(control_period)) ++misses;
  m["timing"] = {{"control_compute_us_p50", percentile(control_us, 0.5)},
                 {"control_compute_us_p99", percentile(control_us, 0.99)},
                 {"deadline_misses", misses}};
  m["events"] = summary.events;
  if (opt.export_dataset)
    m["dataset"] = {{"images", exported}, {"images_with_anomaly", exported_with_anomaly}};
  if (params.anomaly.enabled) {
    for (const AlarmEvent& a : fw.alarms())
      scorer.addAlarm(a, static_cast<double>(a.stamp_ns) / 1e9, poseAt(a.stamp_ns));
    m["anomaly"] = scorer.anomalyJson(params.anomaly.method);
    m["anomaly"]["alarms"] = fw.alarms().size();
    m["anomaly"]["frames_processed"] = fw.anomalyStatus().frames_processed;
    m["anomaly"]["frames_dropped"] = fw.anomalyStatus().frames_dropped;
    m["anomaly"]["siren_activations"] = outputs.activations(drivers::GpioOutput::kSiren);
    m["anomaly"]["alarm_lamp_activations"] = outputs.activations(drivers::GpioOutput::kAlarmLamp);
    m["tracking"] = scorer.trackingJson();
    m["timing"]["anomaly_ms_p50"] = percentile(anomaly_ms, 0.5);
    m["timing"]["anomaly_ms_p99"] = percentile(anomaly_ms, 0.99);
    summary.alarms = static_cast<int>(fw.alarms().size());
    summary.false_alarms = scorer.falseAlarms();
    summary.suitcase_alarms = scorer.alarmsFor("suitcase");
    summary.person_alarms = scorer.alarmsFor("person");
    summary.tracking_error_px = scorer.meanPersonErrorPx();
    summary.tracking_error_all_px = scorer.meanTrackingErrorPx();
    summary.person_lock_s = scorer.lockSeconds("person");
    summary.suitcase_lock_s = scorer.lockSeconds("suitcase");
    summary.first_filter_tracking_error_px = scorer.firstFilterPersonErrorPx();
    summary.first_filter_person_lock_s = scorer.firstFilterLockSeconds("person");
    if (opt.write_files) {
      std::ofstream tracking_csv(opt.out_dir / "tracking.csv");
      scorer.writeFrameCsv(tracking_csv);
    }
  }

  if (opt.write_files) {
    std::ofstream csv(opt.out_dir / "trajectory.csv");
    csv << "t_s,x_m,y_m,heading_rad,d_est_m,theta_delta_est_rad,v_mps,omega_radps,state,lateral_m,along_"
           "error_m,confidence\n";
    for (const Sample& s : samples) {
      csv << s.t_s - static_cast<double>(patrol_start_ns) / 1e9 << ',' << s.truth.x_m << ',' << s.truth.y_m
          << ',' << s.truth.heading_rad << ',' << s.status.navigation.distance_m << ','
          << s.status.navigation.theta_delta_rad << ',' << s.status.command_linear_mps << ','
          << s.status.command_angular_radps << ',' << toString(s.status.state) << ',' << s.closest.distance_m
          << ',' << s.status.navigation.distance_m - s.closest.along_m << ','
          << s.status.navigation.confidence_mass << '\n';
    }
    std::ofstream taught_csv(opt.out_dir / "taught_path.csv");
    taught_csv << "x_m,y_m,heading_rad\n";
    for (const Pose2D& p : taught.points())
      taught_csv << p.x_m << ',' << p.y_m << ',' << p.heading_rad << '\n';
    std::ofstream(opt.out_dir / "metrics.json") << m.dump(2) << '\n';
    // The pictures people look at: top-down paths, lateral error along the route.
    TopDownPlotInput top;
    top.world = &*world;
    for (const Pose2D& p : taught.points()) top.taught.push_back({p.x_m, p.y_m});
    LateralPlotInput lateral;
    for (const Sample& s : samples) {
      top.repeated.push_back({s.truth.x_m, s.truth.y_m});
      lateral.route_distance_m.push_back(s.closest.along_m);
      lateral.lateral_error_m.push_back(s.closest.signed_m);
    }
    if (opt.suitcase) top.anomalies.push_back({world->suitcase.centre.x_m, world->suitcase.centre.y_m});
    if (opt.person)
      for (const auto& p : world->person.path) top.anomalies.push_back({p.x_m, p.y_m});
    char title[160];
    std::snprintf(title, sizeof title, "%s, seed %llu: %s, lateral RMS %.1f cm after convergence",
                  world->name.c_str(), static_cast<unsigned long long>(opt.seed),
                  completed ? "completed" : "NOT completed", 100.0 * lat_rms);
    top.title = title;
    lateral.title = title;
    lateral.convergence_m = convergence ? *convergence : -1.0;
    if (auto r = writeTopDownPlot(opt.out_dir / "top_down.png", top); !r) return makeError(r.error().message);
    if (!lateral.route_distance_m.empty())
      if (auto r = writeLateralErrorPlot(opt.out_dir / "lateral_error.png", lateral); !r)
        return makeError(r.error().message);
    if (!csv || !taught_csv) return makeError("cannot write into " + opt.out_dir.string());
  }
  return summary;
}

}  // namespace vigil::app
