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
//   [camera]    backend = "sim" | "replay" | "v4l2" | "video"; file (camera
//               model, config/cameras; required but for sim); device (replay:
//               a folder of images; v4l2: /dev/videoN or /dev/v4l/by-id/...)
//               v4l2: fourcc ("MJPG" | "YUYV"), width, height (default: the
//               camera file's image size, which they must equal), fps;
//               video: video (a video file or a folder of images), rate (fps;
//               0: the file's own timing), loop;
//               v4l2 and video: stall_timeout_ms, reconnect_ms
//               (docs/drivers-camera.md). A key of another backend is an error.
//   [base]      backend = "sim" | "sim-arcos" | "pioneer" | "agilex"; device
//               (pioneer: the serial port, e.g. /dev/ttyUSB0); the ARCOS link
//               (pioneer and sim-arcos, docs/drivers-serial.md): baud (9600 |
//               19200 | 38400 | 57600 | 115200, HOSTBAUD after the handshake),
//               command_rate_hz (1-100), link_timeout_ms (50-10000), use_vel2.
//               sim-arcos: the simulated world's base behind an ARCOS
//               controller simulator on a pty, driven through the Pioneer
//               driver (needs io_hz >= 20). agilex (SocketCAN, AgileX protocol
//               v2, docs/drivers-linux.md; needs io_hz >= 50): interface
//               ("can0"), track_width_m, max_linear_mps, max_angular_radps,
//               command_period_ms, command_timeout_ms, link_timeout_ms,
//               enable_retry_ms, enable_timeout_ms. A key of another backend
//               is an error (the ARCOS keys with agilex, the CAN keys without).
//   [joystick]  backend = "scripted" | "evdev" | "none"; evdev: device
//               (/dev/input/eventN) or name (a substring of the pad's name,
//               searched in /dev/input), required (fail at start when the pad
//               is absent; else wait for it); the teleop profile: axis_linear,
//               axis_angular, scale_linear, scale_angular, enable_button (the
//               deadman), deadzone
//   [navigation] the steering law: gain_per_s, max_turn_rate_radps,
//               straight_speed_mps, turn_speed_mps
//   [gpio]      backend = "sim" | "gpiod" | "none"; gpiod (libgpiod 1.6,
//               docs/drivers-linux.md): debounce_ms (0-1000), consumer, and a
//               sub-table per role, each required: [gpio.teach],
//               [gpio.patrol], [gpio.reset] (buttons), [gpio.alarm_lamp],
//               [gpio.fault_lamp], [gpio.siren] (outputs), with chip
//               ("gpiochip0", a path, label or number), line (the offset; -1:
//               not wired), active_low, bias (buttons only: "as-is" |
//               "pull-up" | "pull-down" | "disabled")
//   [safety]    camera_timeout_ms, base_timeout_ms, control_miss_limit,
//               confidence_floor, confidence_slow_factor, confidence_timeout_ms,
//               deadman_fault
//   [mission]   loop_patrol, hold_in_alarm
//   [anomaly]   enabled, file (config/anomaly.toml format), method (overrides the file's)
//   [sim]       world (lab | corridor | office | a world file), seed,
//               anomalies (none | suitcase | person | all), lighting (none | dim | lamp-off),
//               operator ("teach-then-patrol": a simulated operator presses the
//               buttons and drives the pad; "none"), operator_reset_s
// The hardware backends' devices need not exist when the file is checked
// (a robot file is checked on a laptop): they are opened at start
// (app/hardware.hpp).
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "vigil/app/firmware.hpp"
#include "vigil/drivers/hw/agilex_protocol.hpp"
#include "vigil/drivers/hw/evdev_joystick.hpp"
#include "vigil/drivers/hw/gpiod_backend.hpp"
#include "vigil/drivers/hw/pioneer_base.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::app {

struct DeviceConfig {
  std::string backend;
  std::string device;  // path, where the backend has one
};

// [camera] keys of the capture-thread backends (vigil/drivers/v4l2_camera.hpp,
// vigil/drivers/video_replay_camera.hpp).
struct CameraCaptureConfig {
  std::string fourcc = "MJPG";  // v4l2
  int width = 0;                // v4l2; after parsing: the camera file's image size
  int height = 0;
  double fps = 30.0;
  std::filesystem::path video;  // video: a video file or a folder of images
  double rate = 0.0;            // video: frames per second; 0: the file's own timing
  bool loop = false;            // video
  double stall_timeout_ms = 200.0;
  double reconnect_ms = 500.0;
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
  CameraCaptureConfig camera_capture;  // backend = "v4l2" | "video"
  DeviceConfig base{"sim", ""};
  drivers::hw::PioneerParams pioneer;   // [base] backend = "pioneer" | "sim-arcos" (device: base.device)
  drivers::hw::AgilexCanConfig agilex;  // [base] backend = "agilex"
  DeviceConfig joystick{"scripted", ""};
  drivers::hw::EvdevConfig evdev;  // [joystick] backend = "evdev" (path: joystick.device)
  DeviceConfig gpio{"sim", ""};
  drivers::hw::GpiodConfig gpiod;  // [gpio] backend = "gpiod"
  SimWorldConfig sim;

  bool usesSimulation() const {
    return camera.backend == "sim" || base.backend == "sim" || base.backend == "sim-arcos";
  }
  // A robot's own base: the firmware runs on app::HardwareDevices.
  bool realBase() const { return base.backend == "pioneer" || base.backend == "agilex"; }
  bool baseOverArcos() const { return base.backend == "pioneer" || base.backend == "sim-arcos"; }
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
