#pragma once
// The robot's configuration file (config/*.toml; /etc/vigil/robot.toml on a
// robot): which backend drives each device, the task rates, the safety
// thresholds, the mission options, where routes and events live, and the
// algorithm files. Validated as a whole at start: every error is one line
// "<file>:<line>:<column>: <what>" naming the key; unknown keys are errors.
// Relative paths are relative to the file's folder.
//
//   [robot]     name, route_file, events_dir
//   [tasks]     control_hz (1-30), safety_hz (10-1000), io_hz (1-200),
//               telemetry_hz (0.1-50), realtime (threads, SCHED_FIFO where
//               allowed; false: lockstep, simulation only)
//   [camera]    backend = "sim" | "replay"; file (camera model, config/cameras;
//               required for replay); device (replay: a folder of images)
//   [base]      backend = "sim"
//   [joystick]  backend = "scripted" | "none"; the teleop profile: axis_linear,
//               axis_angular, scale_linear, scale_angular, enable_button (the
//               deadman), deadzone
//   [navigation] the steering law: gain_per_s, max_turn_rate_radps,
//               straight_speed_mps, turn_speed_mps
//   [gpio]      backend = "sim" | "none"
//   [safety]    camera_timeout_ms, base_timeout_ms, control_miss_limit,
//               confidence_floor, confidence_slow_factor, confidence_timeout_ms,
//               deadman_fault
//   [mission]   loop_patrol, hold_in_alarm
//   [anomaly]   enabled, file (config/anomaly.toml format), method (overrides the file's)
//   [sim]       world (lab | corridor | office | a world file), seed,
//               anomalies (none | suitcase | person | all), lighting (none | dim | lamp-off),
//               operator ("teach-then-patrol": a simulated operator presses the
//               buttons and drives the pad; "none"), operator_reset_s
// The hardware backends (serial and CAN bases, libgpiod, evdev, V4L2) are
// added by the drivers; a backend this build does not have is an error.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "vigil/app/firmware.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::app {

struct DeviceConfig {
  std::string backend;
  std::string device;  // path, where the backend has one
};

struct SimWorldConfig {
  std::string world = "office";
  std::filesystem::path world_file;  // resolved
  std::uint64_t seed = 1;
  std::string anomalies = "none";
  std::string lighting = "none";
  std::string operator_script = "teach-then-patrol";
  double operator_reset_s = 3.0;
  // The route the operator teaches, replacing the world's ([[x, y], ...] in
  // metres; at least two points): the world is the building, the route is
  // where this robot is sent.
  std::vector<std::array<double, 2>> route;
};

struct RobotConfig {
  std::filesystem::path source;  // the file it was read from
  std::string name = "vigil";
  bool realtime = true;
  FirmwareParams firmware;             // tasks, camera, safety, mission, anomaly, route_file, events_dir
  std::filesystem::path camera_file;   // empty: the simulated camera
  std::filesystem::path anomaly_file;  // empty: built-in values
  DeviceConfig camera{"sim", ""};
  DeviceConfig base{"sim", ""};
  DeviceConfig joystick{"scripted", ""};
  DeviceConfig gpio{"sim", ""};
  SimWorldConfig sim;

  bool usesSimulation() const { return camera.backend == "sim" || base.backend == "sim"; }
};

Expected<RobotConfig> parseRobotConfig(std::string_view toml, std::string_view source_name,
                                       const std::filesystem::path& base_dir);
// As parseRobotConfig; also fails when the file cannot be read.
Expected<RobotConfig> loadRobotConfig(const std::filesystem::path& path);

// The effective configuration as a robot file (every key, defaults filled
// in, paths absolute): `vigil config dump`. parseRobotConfig() reads it back
// into the same configuration.
std::string formatRobotConfig(const RobotConfig& config);

}  // namespace vigil::app
