#include "vigil/app/robot_config.hpp"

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
  if (camera != nullptr) {
    rd.checkKeys(*camera, "camera", {"backend", "file", "device"});
    c.camera.backend = rd.choice(*camera, "camera", "backend", c.camera.backend, {"sim", "replay"});
    c.camera_file = resolve(base_dir, rd.string(*camera, "camera", "file", ""));
    c.camera.device = resolve(base_dir, rd.string(*camera, "camera", "device", "")).string();
  }
  if (const auto* t = rd.table(root, "", "base", false)) {
    rd.checkKeys(*t, "base", {"backend", "device"});
    c.base.backend = rd.choice(*t, "base", "backend", c.base.backend, {"sim"});
    c.base.device = rd.string(*t, "base", "device", "");
  }
  if (const auto* t = rd.table(root, "", "joystick", false)) {
    rd.checkKeys(*t, "joystick",
                 {"backend", "device", "axis_linear", "axis_angular", "scale_linear", "scale_angular",
                  "enable_button", "deadzone"});
    c.joystick.backend = rd.choice(*t, "joystick", "backend", c.joystick.backend, {"scripted", "none"});
    c.joystick.device = rd.string(*t, "joystick", "device", "");
    // The teleop profile (ROS teleop_twist_joy's names).
    drivers::TeleopMapping& m = fw.teleop;
    m.axis_linear = rd.integer(*t, "joystick", "axis_linear", 0, m.axis_linear);
    m.axis_angular = rd.integer(*t, "joystick", "axis_angular", 0, m.axis_angular);
    m.scale_linear = rd.numberIn(*t, "joystick", "scale_linear", m.scale_linear, 0.0, 2.0);
    m.scale_angular = rd.numberIn(*t, "joystick", "scale_angular", m.scale_angular, 0.0, 5.0);
    m.enable_button = rd.integer(*t, "joystick", "enable_button", 0, m.enable_button);
    m.deadzone = rd.numberIn(*t, "joystick", "deadzone", m.deadzone, 0.0, 0.9);
  }
  if (const auto* t = rd.table(root, "", "gpio", false)) {
    rd.checkKeys(*t, "gpio", {"backend", "device"});
    c.gpio.backend = rd.choice(*t, "gpio", "backend", c.gpio.backend, {"sim", "none"});
    c.gpio.device = rd.string(*t, "gpio", "device", "");
  }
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
  if (c.camera.backend == "replay") {
    if (c.camera_file.empty())
      return makeError(at(camera, "backend") + ": the replay camera needs [camera] file (its camera model)");
    std::error_code ec;
    if (c.camera.device.empty() || !fs::is_directory(c.camera.device, ec))
      return makeError(at(camera, "device") + ": camera device '" + c.camera.device +
                       "' is not a folder of images");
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
  o << "[camera]\nbackend = " << tomlString(c.camera.backend)
    << "\nfile = " << tomlString(c.camera_file.string()) << "\ndevice = " << tomlString(c.camera.device)
    << "\n\n";
  o << "[base]\nbackend = " << tomlString(c.base.backend) << "\ndevice = " << tomlString(c.base.device)
    << "\n\n";
  const drivers::TeleopMapping& m = fw.teleop;
  o << "[joystick]\nbackend = " << tomlString(c.joystick.backend)
    << "\ndevice = " << tomlString(c.joystick.device) << "\naxis_linear = " << m.axis_linear
    << "\naxis_angular = " << m.axis_angular << "\nscale_linear = " << formatDouble(m.scale_linear)
    << "\nscale_angular = " << formatDouble(m.scale_angular) << "\nenable_button = " << m.enable_button
    << "\ndeadzone = " << formatDouble(m.deadzone) << "\n\n";
  const dsp::SteeringParams& st = fw.navigator.steering;
  o << "[navigation]\ngain_per_s = " << formatDouble(st.gain_per_s)
    << "\nmax_turn_rate_radps = " << formatDouble(st.max_turn_rate_radps)
    << "\nstraight_speed_mps = " << formatDouble(st.straight_speed_mps)
    << "\nturn_speed_mps = " << formatDouble(st.turn_speed_mps) << "\n\n";
  o << "[gpio]\nbackend = " << tomlString(c.gpio.backend) << "\ndevice = " << tomlString(c.gpio.device)
    << "\n\n";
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
