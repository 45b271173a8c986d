#pragma once
// A whole teach-then-patrol in a simulated world, through the real firmware
// tasks (Firmware) in the lockstep scheduler: the world's robot base, camera
// and scripted gamepad are driver backends; nothing here steers the robot.
// Used by `vigil sim`, `vigil demo`, the scenario tests and `make sim-eval`.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vigil/app/camera_config.hpp"
#include "vigil/app/firmware.hpp"
#include "vigil/drivers/hw/pioneer_base.hpp"
#include "vigil/drivers/sim/pose.hpp"
#include "vigil/drivers/sim/world.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/dsp/route_model.hpp"

namespace vigil::app {

struct SimOptions {
  std::filesystem::path world_file;  // config/worlds/<name>.toml or any world file
  std::uint64_t seed = 1;
  std::filesystem::path out_dir;  // metrics.json, trajectory.csv, route/ are written here
  bool suitcase = false;          // anomalies during the patrol (not while teaching)
  bool person = false;
  double light_gain = 1.0;  // patrol lighting (teach is at 1.0)
  bool lamp_off = false;
  // Patrol start offset from the route's start: nullopt = drawn from the
  // seed (lateral up to 0.3 m either side, heading up to 10 deg).
  std::optional<double> lateral_offset_m;
  std::optional<double> heading_offset_deg;
  double patrol_odometry_scale = 1.0;  // wheel odometry scale error during the patrol only
  dsp::ReferencePolicy reference_policy =
      dsp::ReferencePolicy::kMaxSeparation;  // 35 cm / 5 deg, or every 7 cm
  double control_rate_hz = 15.0;
  bool camera_effects = true;  // sensor noise, auto gain, blur, vignetting
  // Off: fixed exposure, so a lighting change reaches the images in full
  // (with it the camera's gain control hides most of a global change).
  bool auto_gain = true;
  bool write_files = true;  // trajectory.csv, metrics.json (tests may skip them)
  // Anomaly dataset (docs/datasets.md) from the patrol: every export_every_m
  // the live colour panorama, the matched reference aligned by the estimated
  // theta_delta, and the renderer's ground-truth mask, into out_dir/dataset.
  bool export_dataset = false;
  double export_every_m = 0.25;
  // A few annotated PNGs (live, reference, mask, truth stacked) into out_dir/frames.
  bool record = false;
  // The firmware's anomaly task: this method (dsp::anomalyMethods()), or
  // empty for none. Every score_every-th processed frame is scored against
  // the renderer's truth (metrics.json "anomaly", "tracking").
  std::string anomaly_method = "robust";
  int score_every = 2;
  // Everything else of the anomaly task (config/anomaly.toml); its method is
  // replaced by anomaly_method.
  AnomalyTaskParams anomaly_params;
  // The simulated operator presses the reset button this long after each
  // ALARM begins (lamps and siren off, back to PATROL); < 0: never.
  double operator_reset_s = 3.0;
  // How the firmware reaches the world's base: "direct" (the BaseDriver of
  // the simulated base) or "arcos" (the real serial protocol: PioneerBase
  // -> pty -> ARCOS controller simulator -> the same simulated base; see
  // docs/drivers-serial.md). `pioneer` sets the driver for "arcos" (its
  // device is the pty).
  std::string base_link = "direct";
  drivers::hw::PioneerParams pioneer;
};

struct SimSummary {
  nlohmann::json metrics;  // docs/datasets.md "Simulated run"
  bool completed = false;
  std::optional<double> convergence_m;
  double lateral_rms_m = 0.0;
  double lateral_max_m = 0.0;
  double along_route_rms_m = 0.0;
  double heading_rms_deg = 0.0;
  double realtime_factor = 0.0;     // simulated time / wall time
  std::vector<std::string> events;  // mission transitions, as log lines
  // The anomaly task (when enabled): alarms raised, those attributed to no
  // scenario object, per object, the mean tracking error against the walking
  // person's centroid (the figure) and against the nearest truth blob
  // of any object (the suitcase too), and the lock times from first sight:
  // the person's figures from whichever filter follows it, and the first
  // filter's alone (SimAnomalyScorer).
  int alarms = 0;
  int false_alarms = 0;
  int suitcase_alarms = 0;
  int person_alarms = 0;
  std::optional<double> tracking_error_px;
  std::optional<double> tracking_error_all_px;
  std::optional<double> person_lock_s;
  std::optional<double> suitcase_lock_s;
  std::optional<double> first_filter_tracking_error_px;
  std::optional<double> first_filter_person_lock_s;
};

// Errors: bad world file (names file, line, key), unwritable output folder.
Expected<SimSummary> runSimulation(const SimOptions& options);

// The simulated robot's camera: a 640x480 webcam looking up into the mirror,
// 360x64 navigation panorama.
CameraConfig simulatedCamera();

// Where a route starts: at its first waypoint, facing the second (the world
// loader guarantees at least two).
drivers::sim::Pose2D routeStartPose(const drivers::sim::World& world);

// `name` is a world file path, or the name of a shipped world looked up in
// the configuration folder (VIGIL_CONFIG_DIR, else the build's config/).
std::filesystem::path resolveWorld(const std::string& name);

}  // namespace vigil::app
