#include "vigil/app/robot_config.hpp"

#include <array>
#include <sstream>
#include <system_error>

#include "toml_reader.hpp"
#include "vigil/app/anomaly_config.hpp"
#include "vigil/app/sim_run.hpp"

namespace vigil::app {

namespace {

using detail::formatDouble;
using detail::Reader;
namespace fs = std::filesystem;
constexpr std::size_t kGpioRoleCount = drivers::kGpioButtonCount + drivers::kGpioOutputCount;

fs::path resolve(const fs::path& base_dir, const std::string& p) {
  if (p.empty()) return {};
  const fs::path path(p);
  return path.is_absolute() ? path : (base_dir / path).lexically_normal();
}

std::int64_t msToNs(double ms) {
  return static_cast<std::int64_t>(ms * 1e6);
}
double nsToMs(std::int64_t ns) {
  return static_cast<double>(ns) / 1e6;
}

std::string tomlString(std::string_view s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

}  // namespace

namespace {

// [camera]: the backend and its own keys; a key of another backend is an
// error (it would be silently ignored otherwise).
void parseCamera(Reader& rd, const toml::table& t, const fs::path& base_dir, RobotConfig& c) {
  rd.checkKeys(t, "camera",
               {"backend", "file", "device", "fourcc", "width", "height", "fps", "video", "rate", "loop",
                "stall_timeout_ms", "reconnect_ms"});
  c.camera.backend = rd.choice(t, "camera", "backend", c.camera.backend, {"sim", "replay", "v4l2", "video"});
  c.camera_file = resolve(base_dir, rd.string(t, "camera", "file", ""));
  c.camera.device = resolve(base_dir, rd.string(t, "camera", "device", "")).string();
  const std::string& backend = c.camera.backend;
  const bool v4l2 = backend == "v4l2";
  const bool video = backend == "video";
  auto only = [&](std::string_view key, bool applies, std::string_view backends) {
    if (!rd.failed() && !applies && t.contains(key))
      rd.fail(rd.regionOf(t, key), "'camera." + std::string(key) + "' applies to backend " +
                                       std::string(backends) + " only (backend is \"" + backend + "\")");
  };
  for (std::string_view key : {"fourcc", "width", "height", "fps"}) only(key, v4l2, "\"v4l2\"");
  for (std::string_view key : {"video", "rate", "loop"}) only(key, video, "\"video\"");
  for (std::string_view key : {"stall_timeout_ms", "reconnect_ms"})
    only(key, v4l2 || video, "\"v4l2\" or \"video\"");
  only("device", !video, "\"sim\", \"replay\" or \"v4l2\"");
  CameraCaptureConfig& cc = c.camera_capture;
  cc.fourcc = rd.choice(t, "camera", "fourcc", cc.fourcc, {"MJPG", "YUYV"});
  cc.width = rd.integer(t, "camera", "width", 16, cc.width);
  cc.height = rd.integer(t, "camera", "height", 16, cc.height);
  for (std::string_view key : {"width", "height"})
    if (!rd.failed() && t.contains(key) && (key == "width" ? cc.width : cc.height) > 8192)
      rd.fail(rd.regionOf(t, key), "'camera." + std::string(key) + "' must be at most 8192");
  cc.fps = rd.numberIn(t, "camera", "fps", cc.fps, 1.0, 240.0);
  cc.video = resolve(base_dir, rd.string(t, "camera", "video", ""));
  cc.rate = rd.numberIn(t, "camera", "rate", cc.rate, 0.0, 1000.0);
  cc.loop = rd.boolean(t, "camera", "loop", cc.loop);
  cc.stall_timeout_ms = rd.numberIn(t, "camera", "stall_timeout_ms", cc.stall_timeout_ms, 10.0, 60000.0);
  cc.reconnect_ms = rd.numberIn(t, "camera", "reconnect_ms", cc.reconnect_ms, 10.0, 60000.0);
}

// A key that belongs to other backends of `table` is an error (it would be
// silently ignored otherwise).
void onlyFor(Reader& rd, const toml::table& t, std::string_view table, std::string_view key, bool applies,
             std::string_view backends, const std::string& backend) {
  if (!rd.failed() && !applies && t.contains(key))
    rd.fail(rd.regionOf(t, key), "'" + std::string(table) + "." + std::string(key) + "' applies to backend " +
                                     std::string(backends) + " only (backend is \"" + backend + "\")");
}

// [base]: the ARCOS link's keys (pioneer, sim-arcos; also accepted with the
// sim base, which ignores them, as before) or the AgileX CAN keys.
void parseBase(Reader& rd, const toml::table& t, RobotConfig& c) {
  rd.checkKeys(t, "base",
               {"backend", "device", "baud", "command_rate_hz", "link_timeout_ms", "use_vel2", "interface",
                "track_width_m", "max_linear_mps", "max_angular_radps", "command_period_ms",
                "command_timeout_ms", "enable_retry_ms", "enable_timeout_ms"});
  c.base.backend = rd.choice(t, "base", "backend", c.base.backend, {"sim", "sim-arcos", "pioneer", "agilex"});
  const std::string& backend = c.base.backend;
  const bool agilex = backend == "agilex";
  for (std::string_view key : {"device", "baud", "command_rate_hz", "use_vel2"})
    onlyFor(rd, t, "base", key, !agilex, "\"sim\", \"sim-arcos\" or \"pioneer\"", backend);
  for (std::string_view key :
       {"interface", "track_width_m", "max_linear_mps", "max_angular_radps", "command_period_ms",
        "command_timeout_ms", "enable_retry_ms", "enable_timeout_ms"})
    onlyFor(rd, t, "base", key, agilex, "\"agilex\"", backend);
  c.base.device = rd.string(t, "base", "device", "");
  // The ARCOS link (docs/drivers-serial.md); read whatever the backend so
  // that a dump round-trips, used by pioneer and sim-arcos.
  drivers::hw::PioneerParams& p = c.pioneer;
  p.baud = rd.integer(t, "base", "baud", 9600, p.baud);
  p.command_rate_hz = rd.numberIn(t, "base", "command_rate_hz", p.command_rate_hz, 1.0, 100.0);
  p.use_vel2 = rd.boolean(t, "base", "use_vel2", p.use_vel2);
  // The AgileX base over SocketCAN (docs/drivers-linux.md, protocols.md §2).
  drivers::hw::AgilexCanConfig& a = c.agilex;
  std::int64_t& link_timeout_ns = agilex ? a.link_timeout_ns : p.link_timeout_ns;
  link_timeout_ns = msToNs(rd.numberIn(t, "base", "link_timeout_ms", nsToMs(link_timeout_ns), 50.0, 10000.0));
  a.interface = rd.string(t, "base", "interface", a.interface);
  a.track_width_m = rd.numberIn(t, "base", "track_width_m", a.track_width_m, 0.05, 5.0);
  a.max_linear_mps = rd.numberIn(t, "base", "max_linear_mps", a.max_linear_mps, 0.01, 5.0);
  a.max_angular_radps = rd.numberIn(t, "base", "max_angular_radps", a.max_angular_radps, 0.01, 10.0);
  // 0x111 at 50 Hz (§2): a period of 10-100 ms, within the base's own 500 ms timeout.
  a.command_period_ns =
      msToNs(rd.numberIn(t, "base", "command_period_ms", nsToMs(a.command_period_ns), 10.0, 100.0));
  a.command_timeout_ns =
      msToNs(rd.numberIn(t, "base", "command_timeout_ms", nsToMs(a.command_timeout_ns), 50.0, 5000.0));
  a.enable_retry_ns =
      msToNs(rd.numberIn(t, "base", "enable_retry_ms", nsToMs(a.enable_retry_ns), 10.0, 5000.0));
  a.enable_timeout_ns =
      msToNs(rd.numberIn(t, "base", "enable_timeout_ms", nsToMs(a.enable_timeout_ns), 100.0, 60000.0));
}

// [gpio]: the backend, and for gpiod a sub-table per role (each required,
// so that an unwired role is a decision: line = -1).
constexpr std::array<std::string_view, kGpioRoleCount> kGpioRoles = {"teach",      "patrol",     "reset",
                                                                     "alarm_lamp", "fault_lamp", "siren"};

// Role i of kGpioRoles: the buttons, then the outputs (GpioButton, GpioOutput order).
template <typename Config>
auto& gpioRole(Config& g, std::size_t role) {
  return role < drivers::kGpioButtonCount ? g.buttons[role] : g.outputs[role - drivers::kGpioButtonCount];
}

void parseGpio(Reader& rd, const toml::table& t, RobotConfig& c) {
  rd.checkKeys(t, "gpio",
               {"backend", "device", "debounce_ms", "consumer", "teach", "patrol", "reset", "alarm_lamp",
                "fault_lamp", "siren"});
  c.gpio.backend = rd.choice(t, "gpio", "backend", c.gpio.backend, {"sim", "gpiod", "none"});
  c.gpio.device = rd.string(t, "gpio", "device", "");
  const std::string& backend = c.gpio.backend;
  const bool gpiod = backend == "gpiod";
  onlyFor(rd, t, "gpio", "debounce_ms", gpiod, "\"gpiod\"", backend);
  onlyFor(rd, t, "gpio", "consumer", gpiod, "\"gpiod\"", backend);
  for (std::string_view role : kGpioRoles) onlyFor(rd, t, "gpio", role, gpiod, "\"gpiod\"", backend);
  drivers::hw::GpiodConfig& g = c.gpiod;
  g.debounce_ns = msToNs(rd.numberIn(t, "gpio", "debounce_ms", nsToMs(g.debounce_ns), 0.0, 1000.0));
  g.consumer = rd.string(t, "gpio", "consumer", g.consumer);
  if (!gpiod || rd.failed()) return;
  for (std::size_t i = 0; i < kGpioRoles.size(); ++i) {
    const std::string path = "gpio." + std::string(kGpioRoles[i]);
    const toml::table* r = rd.table(t, "gpio", kGpioRoles[i], false);
    if (r == nullptr) {
      if (!rd.failed())
        rd.fail(rd.regionOf(t, "backend"),
                "[gpio] backend = \"gpiod\" needs [" + path + "] (chip, line; line = -1 if it is not wired)");
      return;
    }
    const bool output = i >= drivers::kGpioButtonCount;
    rd.checkKeys(*r, path, {"chip", "line", "active_low", "bias"});
    if (!rd.failed() && output && r->contains("bias"))
      rd.fail(rd.regionOf(*r, "bias"),
              "'" + path + ".bias' applies to the buttons only (an output drives its line)");
    drivers::hw::GpiodLineConfig& line = gpioRole(g, i);
    line.offset = rd.integer(*r, path, "line", -1);
    line.chip = rd.string(*r, path, "chip", "");
    if (!rd.failed() && line.offset >= 0 && line.chip.empty())
      rd.fail(r->source(), "[" + path + "] is missing required key 'chip' (the line is wired)");
    line.active_low = rd.boolean(*r, path, "active_low", false);
    const std::string bias =
        rd.choice(*r, path, "bias", "as-is", {"as-is", "pull-up", "pull-down", "disabled"});
    line.bias = bias == "pull-up"     ? drivers::hw::GpioBias::kPullUp
                : bias == "pull-down" ? drivers::hw::GpioBias::kPullDown
                : bias == "disabled"  ? drivers::hw::GpioBias::kDisabled
                                      : drivers::hw::GpioBias::kAsIs;
  }
}

const char* biasName(drivers::hw::GpioBias bias) {
  switch (bias) {
    case drivers::hw::GpioBias::kPullUp:
      return "pull-up";
    case drivers::hw::GpioBias::kPullDown:
      return "pull-down";
    case drivers::hw::GpioBias::kDisabled:
      return "disabled";
    case drivers::hw::GpioBias::kAsIs:
      break;
  }
  return "as-is";
}

// [camera] as a whole, before the camera file is read.
template <typename At>
Expected<void> checkCamera(const RobotConfig& c, const At& at, const toml::table* camera) {
  const std::string& backend = c.camera.backend;
  if (backend == "sim") return {};
  if (c.camera_file.empty())
    return makeError(at(camera, "backend") + ": the " + backend +
                     " camera needs [camera] file (its camera model)");
  std::error_code ec;
  if (backend == "replay" && (c.camera.device.empty() || !fs::is_directory(c.camera.device, ec)))
    return makeError(at(camera, "device") + ": camera device '" + c.camera.device +
                     "' is not a folder of images");
  // The device need not be there at check time (a robot file is checked on
  // a laptop; the camera may be plugged in later): V4L2 opens it at start.
  if (backend == "v4l2" && c.camera.device.empty())
    return makeError(at(camera, "backend") +
                     ": the v4l2 camera needs [camera] device (/dev/videoN or "
                     "/dev/v4l/by-id/...)");
  // Shorter than two frame periods, every late frame would count as a stall.
  if (backend == "v4l2" && c.camera_capture.stall_timeout_ms < 2000.0 / c.camera_capture.fps)
    return makeError(at(camera, "stall_timeout_ms") + ": camera stall_timeout_ms " +
                     formatDouble(c.camera_capture.stall_timeout_ms) +
                     " is shorter than two frame periods at " + formatDouble(c.camera_capture.fps) + " fps");
  if (backend == "video") {
    const fs::path& v = c.camera_capture.video;
    if (v.empty()) return makeError(at(camera, "backend") + ": the video camera needs [camera] video");
    if (!fs::exists(v, ec))
      return makeError(at(camera, "video") + ": camera video '" + v.string() + "': no such file or folder");
    if (fs::is_directory(v, ec) && c.camera_capture.rate <= 0.0)
      return makeError(at(camera, "video") + ": camera video '" + v.string() +
                       "' is a folder of images: give [camera] rate (fps) > 0");
  }
  return {};
}

// The V4L2 mode is the camera file's image size: the unwarper is built for it.
template <typename At>
Expected<void> checkCameraSize(RobotConfig& c, const At& at, const toml::table* camera) {
  if (c.camera.backend != "v4l2") return {};
  CameraCaptureConfig& cc = c.camera_capture;
  const int w = c.firmware.camera.image_width;
  const int h = c.firmware.camera.image_height;
  if (cc.width != 0 && cc.width != w)
    return makeError(at(camera, "width") + ": camera width " + std::to_string(cc.width) +
                     " differs from the camera file's image_width " + std::to_string(w));
  if (cc.height != 0 && cc.height != h)
    return makeError(at(camera, "height") + ": camera height " + std::to_string(cc.height) +
                     " differs from the camera file's image_height " + std::to_string(h));
  cc.width = w;
  cc.height = h;
  return {};
}

Expected<RobotConfig> parse(std::string_view toml_text, std::string_view source_name,
                            const fs::path& base_dir) {
  auto parsed = detail::parseToml(toml_text, source_name);
  if (!parsed) return parsed.error();
  const toml::table& root = *parsed;
  Reader rd(source_name);
  RobotConfig c;
  c.source = std::string(source_name);
  FirmwareParams& fw = c.firmware;
  rd.checkKeys(root, "",
               {"robot", "tasks", "camera", "base", "joystick", "gpio", "navigation", "safety", "mission",
                "anomaly", "sim"});

  if (const auto* t = rd.table(root, "", "robot", true)) {
    rd.checkKeys(*t, "robot", {"name", "route_file", "events_dir"});
    c.name = rd.string(*t, "robot", "name", c.name);
    fw.route_file = resolve(base_dir, rd.string(*t, "robot", "route_file"));
    fw.events_dir = resolve(base_dir, rd.string(*t, "robot", "events_dir", ""));
  }
  if (const auto* t = rd.table(root, "", "tasks", false)) {
    rd.checkKeys(*t, "tasks", {"control_hz", "safety_hz", "io_hz", "telemetry_hz", "realtime"});
    TaskRates& r = fw.tasks;
    r.control_hz = rd.numberIn(*t, "tasks", "control_hz", r.control_hz, 1.0, 30.0);
    r.safety_hz = rd.numberIn(*t, "tasks", "safety_hz", r.safety_hz, 10.0, 1000.0);
    r.io_hz = rd.numberIn(*t, "tasks", "io_hz", r.io_hz, 1.0, 200.0);
    r.telemetry_hz = rd.numberIn(*t, "tasks", "telemetry_hz", r.telemetry_hz, 0.1, 50.0);
    c.realtime = rd.boolean(*t, "tasks", "realtime", c.realtime);
  }
  const toml::table* camera = rd.table(root, "", "camera", false);
  if (camera != nullptr) parseCamera(rd, *camera, base_dir, c);
  const toml::table* base = rd.table(root, "", "base", false);
  if (base != nullptr) parseBase(rd, *base, c);
  const toml::table* joystick = rd.table(root, "", "joystick", false);
  if (const auto* t = joystick) {
    rd.checkKeys(*t, "joystick",
                 {"backend", "device", "name", "required", "axis_linear", "axis_angular", "scale_linear",
                  "scale_angular", "enable_button", "deadzone"});
    c.joystick.backend =
        rd.choice(*t, "joystick", "backend", c.joystick.backend, {"scripted", "evdev", "none"});
    c.joystick.device = rd.string(*t, "joystick", "device", "");
    onlyFor(rd, *t, "joystick", "name", c.joystick.backend == "evdev", "\"evdev\"", c.joystick.backend);
    onlyFor(rd, *t, "joystick", "required", c.joystick.backend == "evdev", "\"evdev\"", c.joystick.backend);
    // The gamepad over evdev (docs/drivers-linux.md, protocols.md §4).
    c.evdev.name = rd.string(*t, "joystick", "name", "");
    c.evdev.required = rd.boolean(*t, "joystick", "required", c.evdev.required);
    // The teleop profile (ROS teleop_twist_joy's names).
    drivers::TeleopMapping& m = fw.teleop;
    m.axis_linear = rd.integer(*t, "joystick", "axis_linear", 0, m.axis_linear);
    m.axis_angular = rd.integer(*t, "joystick", "axis_angular", 0, m.axis_angular);
    m.scale_linear = rd.numberIn(*t, "joystick", "scale_linear", m.scale_linear, 0.0, 2.0);
    m.scale_angular = rd.numberIn(*t, "joystick", "scale_angular", m.scale_angular, 0.0, 5.0);
    m.enable_button = rd.integer(*t, "joystick", "enable_button", 0, m.enable_button);
    m.deadzone = rd.numberIn(*t, "joystick", "deadzone", m.deadzone, 0.0, 0.9);
  }
  const toml::table* gpio = rd.table(root, "", "gpio", false);
  if (gpio != nullptr) parseGpio(rd, *gpio, c);
  if (const auto* t = rd.table(root, "", "navigation", false)) {
    // The steering law (paper §3.6): the robot profile's patrol speeds.
    rd.checkKeys(*t, "navigation",
                 {"gain_per_s", "max_turn_rate_radps", "straight_speed_mps", "turn_speed_mps"});
    dsp::SteeringParams& st = fw.navigator.steering;
    st.gain_per_s = rd.numberIn(*t, "navigation", "gain_per_s", st.gain_per_s, 0.1, 20.0);
    st.max_turn_rate_radps =
        rd.numberIn(*t, "navigation", "max_turn_rate_radps", st.max_turn_rate_radps, 0.05, 5.0);
    st.straight_speed_mps =
        rd.numberIn(*t, "navigation", "straight_speed_mps", st.straight_speed_mps, 0.01, 2.0);
    st.turn_speed_mps = rd.numberIn(*t, "navigation", "turn_speed_mps", st.turn_speed_mps, 0.01, 2.0);
  }
  if (const auto* t = rd.table(root, "", "safety", false)) {
    rd.checkKeys(*t, "safety",
                 {"camera_timeout_ms", "base_timeout_ms", "control_miss_limit", "confidence_floor",
                  "confidence_slow_factor", "confidence_timeout_ms", "deadman_fault"});
    SafetyParams& s = fw.safety;
    s.camera_timeout_ns =
        msToNs(rd.numberIn(*t, "safety", "camera_timeout_ms", nsToMs(s.camera_timeout_ns), 10.0, 10000.0));
    s.base_timeout_ns =
        msToNs(rd.numberIn(*t, "safety", "base_timeout_ms", nsToMs(s.base_timeout_ns), 10.0, 10000.0));
    s.control_miss_limit = rd.integer(*t, "safety", "control_miss_limit", 1, s.control_miss_limit);
    s.confidence_floor = rd.numberIn(*t, "safety", "confidence_floor", s.confidence_floor, 0.0, 0.99);
    s.confidence_slow_factor =
        rd.numberIn(*t, "safety", "confidence_slow_factor", s.confidence_slow_factor, 0.01, 1.0);
    s.confidence_timeout_ns = msToNs(
        rd.numberIn(*t, "safety", "confidence_timeout_ms", nsToMs(s.confidence_timeout_ns), 50.0, 60000.0));
    s.deadman_fault = rd.boolean(*t, "safety", "deadman_fault", s.deadman_fault);
  }
  if (const auto* t = rd.table(root, "", "mission", false)) {
    rd.checkKeys(*t, "mission", {"loop_patrol", "hold_in_alarm"});
    fw.mission.loop_patrol = rd.boolean(*t, "mission", "loop_patrol", fw.mission.loop_patrol);
    fw.mission.hold_in_alarm = rd.boolean(*t, "mission", "hold_in_alarm", fw.mission.hold_in_alarm);
  }
  const toml::table* anomaly = rd.table(root, "", "anomaly", false);
  std::string method_override;
  bool anomaly_enabled = true;
  if (anomaly != nullptr) {
    rd.checkKeys(*anomaly, "anomaly", {"enabled", "file", "method"});
    anomaly_enabled = rd.boolean(*anomaly, "anomaly", "enabled", true);
    c.anomaly_file = resolve(base_dir, rd.string(*anomaly, "anomaly", "file", ""));
    method_override = rd.string(*anomaly, "anomaly", "method", "");
  }
  if (const auto* t = rd.table(root, "", "sim", false)) {
    rd.checkKeys(*t, "sim",
                 {"world", "seed", "anomalies", "lighting", "operator", "operator_reset_s", "route"});
    SimWorldConfig& s = c.sim;
    s.world = rd.string(*t, "sim", "world", s.world);
    s.seed = static_cast<std::uint64_t>(rd.integer(*t, "sim", "seed", 0, static_cast<int>(s.seed)));
    s.anomalies = rd.choice(*t, "sim", "anomalies", s.anomalies, {"none", "suitcase", "person", "all"});
    s.lighting = rd.choice(*t, "sim", "lighting", s.lighting, {"none", "dim", "lamp-off"});
    s.operator_script = rd.choice(*t, "sim", "operator", s.operator_script, {"teach-then-patrol", "none"});
    s.operator_reset_s = rd.numberIn(*t, "sim", "operator_reset_s", s.operator_reset_s, -1.0, 3600.0);
    if (const toml::node* route = t->get("route")) {
      const toml::array* points = route->as_array();
      bool ok = points != nullptr && points->size() >= 2;
      for (std::size_t i = 0; ok && i < points->size(); ++i) {
        const toml::array* p = (*points)[i].as_array();
        ok = p != nullptr && p->size() == 2 && (*p)[0].is_number() && (*p)[1].is_number();
        if (ok)
          s.route.push_back({(*p)[0].value<double>().value_or(0.0), (*p)[1].value<double>().value_or(0.0)});
      }
      if (!ok)
        rd.fail(route->source(), "'sim.route' must be [[x, y], ...] with at least two points (metres)");
    }
  }
  if (rd.failed()) return rd.error();

  // Whole-file checks, each naming the key it is about.
  auto at = [&](const toml::table* t, std::string_view key) {
    return detail::location(source_name, t != nullptr ? rd.regionOf(*t, key) : root.source());
  };
  if (auto ok = checkCamera(c, at, camera); !ok) return ok.error();
  if (drivers::hw::arcos::hostBaudCode(c.pioneer.baud) < 0)
    return makeError(at(base, "baud") + ": [base] baud must be 9600, 19200, 38400, 57600 or 115200, not " +
                     std::to_string(c.pioneer.baud));
  if (c.base.backend == "pioneer" && c.base.device.empty())
    return makeError(at(base, "device") + ": [base] backend = \"pioneer\" needs device (the serial port)");
  c.pioneer.device = c.base.device;
  if (c.baseOverArcos() && fw.tasks.io_hz < 20.0)
    return makeError(at(base, "backend") + ": [base] backend = \"" + c.base.backend +
                     "\" needs [tasks] io_hz >= 20 (the io task services the serial link every 50 ms)");
  if (c.base.backend == "agilex") {
    if (auto ok = c.agilex.validate(); !ok)
      return makeError(at(base, "interface") + ": " + ok.error().message);
    // 0x111 goes out from the io task's service(): it must run at least as
    // often as the command period (protocols.md §2: 50 Hz).
    if (fw.tasks.io_hz < 1e9 / static_cast<double>(c.agilex.command_period_ns) - 1e-9)
      return makeError(at(base, "backend") + ": [base] backend = \"agilex\" needs [tasks] io_hz >= " +
                       formatDouble(1e9 / static_cast<double>(c.agilex.command_period_ns)) +
                       " (0x111 every command_period_ms, sent by the io task)");
  }
  c.evdev.path = c.joystick.device;
  if (c.joystick.backend == "evdev") {
    if (c.evdev.path.empty() && c.evdev.name.empty())
      return makeError(at(joystick, "backend") +
                       ": [joystick] backend = \"evdev\" needs device "
                       "(/dev/input/eventN) or name (a substring of the pad's name)");
    if (auto ok = c.evdev.validate(); !ok)
      return makeError(at(joystick, "device") + ": [joystick]: " + ok.error().message);
  }
  if (c.gpio.backend == "gpiod") {
    if (auto ok = c.gpiod.validate(); !ok)
      return makeError(at(gpio, "backend") + ": [gpio]: " + ok.error().message);
  }
  if (auto m = fw.teleop.validate(); !m)
    return makeError(at(nullptr, "") + ": [joystick]: " + m.error().message);
  if (!c.camera_file.empty()) {
    auto cam = loadCameraConfig(c.camera_file);
    if (!cam) return makeError(at(camera, "file") + ": " + cam.error().message);
    fw.camera = *cam;
  } else {
    fw.camera = simulatedCamera();
  }
  if (auto ok = checkCameraSize(c, at, camera); !ok) return ok.error();
  if (!c.anomaly_file.empty()) {
    auto a = loadAnomalyConfig(c.anomaly_file);
    if (!a) return makeError(at(anomaly, "file") + ": " + a.error().message);
    fw.anomaly = *a;
  }
  fw.anomaly.enabled = anomaly_enabled;
  if (!method_override.empty()) {
    if (auto d = dsp::makeAnomalyDetector(method_override, fw.anomaly.detector); !d)
      return makeError(at(anomaly, "method") + ": " + d.error().message);
    fw.anomaly.method = method_override;
  }
  if (c.usesSimulation()) {
    c.sim.world_file = resolveWorld(c.sim.world);
    std::error_code ec;
    if (!fs::is_regular_file(c.sim.world_file, ec))
      return makeError(detail::location(source_name, root.source()) + ": [sim] world '" + c.sim.world +
                       "': no such world file " + c.sim.world_file.string());
  }
  return c;
}

}  // namespace

Expected<RobotConfig> parseRobotConfig(std::string_view toml_text, std::string_view source_name,
                                       const fs::path& base_dir) {
  auto c = parse(toml_text, source_name, base_dir);
  if (!c) return makeError(Reader::oneLine(c.error().message));  // values quoted back stay on one line
  return c;
}

Expected<RobotConfig> loadRobotConfig(const fs::path& path) {
  auto text = detail::readConfigText(path, "robot configuration");
  if (!text) return text.error();
  std::error_code ec;
  const fs::path dir = fs::absolute(path, ec).parent_path();
  return parseRobotConfig(*text, path.string(), dir);
}

namespace {
// [camera] with the keys of its backend only (the others are errors there).
void formatCamera(std::ostream& o, const RobotConfig& c) {
  const std::string& backend = c.camera.backend;
  const CameraCaptureConfig& cc = c.camera_capture;
  o << "[camera]\nbackend = " << tomlString(backend) << "\nfile = " << tomlString(c.camera_file.string());
  if (backend != "video") o << "\ndevice = " << tomlString(c.camera.device);
  if (backend == "v4l2")
    o << "\nfourcc = " << tomlString(cc.fourcc) << "\nwidth = " << cc.width << "\nheight = " << cc.height
      << "\nfps = " << formatDouble(cc.fps);
  if (backend == "video")
    o << "\nvideo = " << tomlString(cc.video.string()) << "\nrate = " << formatDouble(cc.rate)
      << "\nloop = " << (cc.loop ? "true" : "false");
  if (backend == "v4l2" || backend == "video")
    o << "\nstall_timeout_ms = " << formatDouble(cc.stall_timeout_ms)
      << "\nreconnect_ms = " << formatDouble(cc.reconnect_ms);
  o << "\n\n";
}
}  // namespace

std::string formatRobotConfig(const RobotConfig& c) {
  const FirmwareParams& fw = c.firmware;
  std::ostringstream o;
  auto b = [](bool v) { return v ? "true" : "false"; };
  o << "# The effective configuration of " << c.source.string() << "\n\n";
  o << "[robot]\nname = " << tomlString(c.name) << "\nroute_file = " << tomlString(fw.route_file.string())
    << "\nevents_dir = " << tomlString(fw.events_dir.string()) << "\n\n";
  o << "[tasks]\ncontrol_hz = " << formatDouble(fw.tasks.control_hz)
    << "\nsafety_hz = " << formatDouble(fw.tasks.safety_hz) << "\nio_hz = " << formatDouble(fw.tasks.io_hz)
    << "\ntelemetry_hz = " << formatDouble(fw.tasks.telemetry_hz) << "\nrealtime = " << b(c.realtime)
    << "\n\n";
  formatCamera(o, c);
  if (c.base.backend == "agilex") {
    const drivers::hw::AgilexCanConfig& a = c.agilex;
    o << "[base]\nbackend = \"agilex\"\ninterface = " << tomlString(a.interface)
      << "\ntrack_width_m = " << formatDouble(a.track_width_m)
      << "\nmax_linear_mps = " << formatDouble(a.max_linear_mps)
      << "\nmax_angular_radps = " << formatDouble(a.max_angular_radps)
      << "\ncommand_period_ms = " << formatDouble(nsToMs(a.command_period_ns))
      << "\ncommand_timeout_ms = " << formatDouble(nsToMs(a.command_timeout_ns))
      << "\nlink_timeout_ms = " << formatDouble(nsToMs(a.link_timeout_ns))
      << "\nenable_retry_ms = " << formatDouble(nsToMs(a.enable_retry_ns))
      << "\nenable_timeout_ms = " << formatDouble(nsToMs(a.enable_timeout_ns)) << "\n\n";
  } else {
    o << "[base]\nbackend = " << tomlString(c.base.backend) << "\ndevice = " << tomlString(c.base.device)
      << "\nbaud = " << c.pioneer.baud << "\ncommand_rate_hz = " << formatDouble(c.pioneer.command_rate_hz)
      << "\nlink_timeout_ms = " << formatDouble(nsToMs(c.pioneer.link_timeout_ns))
      << "\nuse_vel2 = " << b(c.pioneer.use_vel2) << "\n\n";
  }
  const drivers::TeleopMapping& m = fw.teleop;
  o << "[joystick]\nbackend = " << tomlString(c.joystick.backend)
    << "\ndevice = " << tomlString(c.joystick.device);
  if (c.joystick.backend == "evdev")
    o << "\nname = " << tomlString(c.evdev.name) << "\nrequired = " << b(c.evdev.required);
  o << "\naxis_linear = " << m.axis_linear << "\naxis_angular = " << m.axis_angular
    << "\nscale_linear = " << formatDouble(m.scale_linear)
    << "\nscale_angular = " << formatDouble(m.scale_angular) << "\nenable_button = " << m.enable_button
    << "\ndeadzone = " << formatDouble(m.deadzone) << "\n\n";
  const dsp::SteeringParams& st = fw.navigator.steering;
  o << "[navigation]\ngain_per_s = " << formatDouble(st.gain_per_s)
    << "\nmax_turn_rate_radps = " << formatDouble(st.max_turn_rate_radps)
    << "\nstraight_speed_mps = " << formatDouble(st.straight_speed_mps)
    << "\nturn_speed_mps = " << formatDouble(st.turn_speed_mps) << "\n\n";
  o << "[gpio]\nbackend = " << tomlString(c.gpio.backend) << "\ndevice = " << tomlString(c.gpio.device)
    << "\n";
  if (c.gpio.backend == "gpiod") {
    const drivers::hw::GpiodConfig& g = c.gpiod;
    o << "debounce_ms = " << formatDouble(nsToMs(g.debounce_ns)) << "\nconsumer = " << tomlString(g.consumer)
      << "\n";
    for (std::size_t i = 0; i < kGpioRoles.size(); ++i) {
      const drivers::hw::GpiodLineConfig& line = gpioRole(g, i);
      o << "\n[gpio." << kGpioRoles[i] << "]\nchip = " << tomlString(line.chip) << "\nline = " << line.offset
        << "\nactive_low = " << b(line.active_low) << "\n";
      if (i < drivers::kGpioButtonCount) o << "bias = \"" << biasName(line.bias) << "\"\n";
    }
  }
  o << "\n";
  const SafetyParams& s = fw.safety;
  o << "[safety]\ncamera_timeout_ms = " << formatDouble(nsToMs(s.camera_timeout_ns))
    << "\nbase_timeout_ms = " << formatDouble(nsToMs(s.base_timeout_ns))
    << "\ncontrol_miss_limit = " << s.control_miss_limit
    << "\nconfidence_floor = " << formatDouble(s.confidence_floor)
    << "\nconfidence_slow_factor = " << formatDouble(s.confidence_slow_factor)
    << "\nconfidence_timeout_ms = " << formatDouble(nsToMs(s.confidence_timeout_ns))
    << "\ndeadman_fault = " << b(s.deadman_fault) << "\n\n";
  o << "[mission]\nloop_patrol = " << b(fw.mission.loop_patrol)
    << "\nhold_in_alarm = " << b(fw.mission.hold_in_alarm) << "\n\n";
  o << "[anomaly]\nenabled = " << b(fw.anomaly.enabled) << "\nfile = " << tomlString(c.anomaly_file.string())
    << "\nmethod = " << tomlString(fw.anomaly.method) << "\n\n";
  o << "[sim]\nworld = " << tomlString(c.sim.world) << "\nseed = " << c.sim.seed
    << "\nanomalies = " << tomlString(c.sim.anomalies) << "\nlighting = " << tomlString(c.sim.lighting)
    << "\noperator = " << tomlString(c.sim.operator_script)
    << "\noperator_reset_s = " << formatDouble(c.sim.operator_reset_s) << "\n";
  if (!c.sim.route.empty()) {
    o << "route = [";
    for (std::size_t i = 0; i < c.sim.route.size(); ++i)
      o << (i > 0 ? ", " : "") << "[" << formatDouble(c.sim.route[i][0]) << ", "
        << formatDouble(c.sim.route[i][1]) << "]";
    o << "]\n";
  }
  return o.str();
}

}  // namespace vigil::app
