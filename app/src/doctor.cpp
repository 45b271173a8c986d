#include "vigil/app/doctor.hpp"

#include <fcntl.h>
#include <grp.h>
#include <linux/capability.h>
#include <linux/input.h>
#include <net/if.h>
#include <net/if_arp.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <optional>
#include <sstream>
#include <string_view>
#include <thread>
#include <utility>

#include "vigil/app/camera_factory.hpp"
#include "vigil/app/sim_hardware.hpp"
#include "vigil/app/task_table.hpp"
#include "vigil/drivers/hw/can_socket.hpp"
#include "vigil/drivers/hw/evdev_joystick.hpp"
#include "vigil/drivers/hw/gpiod_backend.hpp"
#include "vigil/rtos/clock.hpp"
#include "vigil/rtos/rt_task.hpp"

namespace vigil::app {

namespace {

namespace fs = std::filesystem;

DoctorCheck pass(std::string name, std::string what) {
  return {std::move(name), true, std::move(what), {}};
}

DoctorCheck fail(std::string name, std::string cause, std::string fix) {
  return {std::move(name), false, std::move(cause), std::move(fix)};
}

std::string ms(std::int64_t ns) {
  return std::to_string(ns / 1'000'000) + " ms";
}

std::string inQuotes(const std::string& s) {
  return "\"" + s + "\"";
}

// The errno among `candidates` whose strerror() text `message` carries, 0
// when none: the drivers' errors end in strerror() but carry no errno, and
// the fix depends on which it was.
int errnoIn(const std::string& message, std::initializer_list<int> candidates) {
  for (const int e : candidates)
    if (message.find(std::strerror(e)) != std::string::npos) return e;
  return 0;
}

std::string groupName(gid_t gid) {
  std::array<char, 1024> buffer{};
  group g{};
  group* found = nullptr;
  if (::getgrgid_r(gid, &g, buffer.data(), buffer.size(), &found) != 0 || found == nullptr)
    return std::to_string(gid);
  return found->gr_name;
}

std::string addToGroup(const std::string& group) {
  return "add the user to group " + group + " (sudo usermod -aG " + group +
         " $USER, then log in again; the package's vigil user is in it)";
}

// The two commonest reasons a device node cannot be opened, with their own
// fixes, before the driver can only say that open() failed: the node is not
// there (unplugged, another name), or this user may not open it: the fix is
// the node's group (dialout, video, input...) where that group may open it,
// else a udev rule giving it `usual_group`. nullopt: neither.
std::optional<DoctorCheck> nodeProblem(const std::string& name, const std::string& path, bool write,
                                       const std::string& missing_fix, const std::string& usual_group) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    const int e = errno;
    return fail(name, path + ": " + std::strerror(e), missing_fix);
  }
  // AT_EACCESS: the effective IDs, those open() uses.
  if (::faccessat(AT_FDCWD, path.c_str(), write ? (R_OK | W_OK) : R_OK, AT_EACCESS) == 0) return std::nullopt;
  const int e = errno;
  const std::string group = groupName(st.st_gid);
  const std::string cause = path + ": " + std::strerror(e) + " (owner " + std::to_string(st.st_uid) +
                            ", group " + group + ", mode " +
                            [&] {
                              std::ostringstream octal;
                              octal << std::oct << (st.st_mode & 07777);
                              return octal.str();
                            }() +
                            ")";
  const mode_t group_needs = write ? (S_IRGRP | S_IWGRP) : S_IRGRP;
  if (st.st_gid != 0 && (st.st_mode & group_needs) == group_needs)
    return fail(name, cause, addToGroup(group));
  // Root's group, or a group that may not open it: joining it does not help.
  return fail(name, cause,
              "a udev rule giving the device group " + usual_group +
                  " and MODE=\"0660\" (/etc/udev/rules.d/), then " + addToGroup(usual_group));
}

// makeCamera()'s errors start with the robot file's name; the doctor's lines
// follow the file's own OK line, as HardwareDevices' errors do.
std::string withoutFile(const RobotConfig& config, std::string message) {
  if (const std::string file = config.source.string() + ": "; message.rfind(file, 0) == 0)
    message.erase(0, file.size());
  return message;
}

std::string readFirstLine(const fs::path& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}

// A "Key:" line of /proc/self/status, the text after the key ("" if none).
std::string procStatus(const std::string& key) {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind(key + ":", 0) == 0) return line.substr(key.size() + 1);
  return {};
}

// Whether the effective capability set holds `cap` (CAP_SYS_NICE, ...).
bool hasCapability(int cap) {
  const std::string hex = procStatus("CapEff");
  if (hex.empty()) return false;
  const unsigned long long bits = std::stoull(hex, nullptr, 16);
  return ((bits >> static_cast<unsigned>(cap)) & 1ULL) != 0;
}

std::string limitText(rlim_t value) {
  return value == RLIM_INFINITY ? std::string("unlimited") : std::to_string(value);
}

// Another process that has `path` open ("<pid> (<name>)"), or nullopt. Only
// the processes this user may inspect are seen: the service's when run as
// its user, every one as root.
std::optional<std::string> heldByAnother(const std::string& path) {
  std::error_code ec;
  const fs::path target = fs::canonical(path, ec);
  if (ec) return std::nullopt;
  const std::string self = std::to_string(::getpid());
  // increment(ec), not ++: processes come and go while /proc is read.
  for (auto proc = fs::directory_iterator("/proc", ec); !ec && proc != fs::directory_iterator();
       proc.increment(ec)) {
    const std::string pid = proc->path().filename().string();
    if (pid == self || !std::all_of(pid.begin(), pid.end(), [](char c) { return c >= '0' && c <= '9'; }))
      continue;
    std::error_code fd_ec;
    for (auto fd = fs::directory_iterator(proc->path() / "fd", fd_ec);
         !fd_ec && fd != fs::directory_iterator(); fd.increment(fd_ec)) {
      std::error_code link_ec;
      if (fs::read_symlink(fd->path(), link_ec) == target)
        return pid + " (" + readFirstLine(proc->path() / "comm") + ")";
    }
  }
  return std::nullopt;
}

// ---------------------------------------------------------------------------
// Camera

DoctorCheck checkSimCamera(const RobotConfig& config) {
  // The world's own clock: nothing waits on it, the renderer only stamps.
  const rtos::ManualClock clock;
  const auto t0 = std::chrono::steady_clock::now();
  auto hw = SimHardware::create(config, clock);
  if (!hw)
    return fail("camera", "simulated world: " + hw.error().message,
                "check [sim] world and the world file's textures (vigil config check)");
  (*hw)->step(0);  // renders the first frame
  drivers::CameraFrame frame;
  if ((*hw)->devices().camera->grab(frame) != drivers::GrabStatus::kOk)
    return fail("camera", "simulated world: no frame rendered", "report it: the renderer delivered nothing");
  const auto took = std::chrono::steady_clock::now() - t0;
  return pass("camera", (*hw)->devices().camera->describe() + ": " + std::to_string(frame.image.cols) + "x" +
                            std::to_string(frame.image.rows) + " frame rendered in " +
                            ms(std::chrono::duration_cast<std::chrono::nanoseconds>(took).count()));
}

std::string cameraFix(const RobotConfig& config) {
  const std::string& backend = config.camera.backend;
  if (backend == "v4l2")
    return "v4l2-ctl -d " + config.camera.device +
           " --list-formats-ext lists the camera's modes: set [camera] fourcc, fps and a size it has (the "
           "camera file's); close any other program using it";
  if (backend == "video") return "check [camera] video: a video file OpenCV can read, or a folder of images";
  return "check [camera] device: a folder of images";
}

}  // namespace

std::string formatCheck(const DoctorCheck& check) {
  if (check.ok) return "OK   " + check.name + ": " + check.what;
  return "FAIL " + check.name + ": " + check.what + " — " + check.fix;
}

DoctorCheck checkCamera(const RobotConfig& config, const DoctorTimeouts& timeouts) {
  const std::string name = "camera";
  if (config.camera.backend == "sim") return checkSimCamera(config);
  if (config.camera.backend == "v4l2") {
    if (auto problem = nodeProblem(name, config.camera.device, /*write=*/true,
                                   "plug the camera in, or set [camera] device (v4l2-ctl --list-devices; "
                                   "/dev/v4l/by-id/... names stay the same across reboots)",
                                   "video"))
      return *problem;
  }
  const rtos::MonotonicClock clock;
  std::vector<std::string> warnings;
  const rtos::TimeNs t0 = clock.now();
  auto camera = makeCamera(config, clock, &warnings);
  if (!camera) return fail(name, withoutFile(config, camera.error().message), cameraFix(config));
  drivers::CameraFrame frame;
  drivers::GrabStatus status = drivers::GrabStatus::kNoFrame;
  bool failed = false;  // the capture thread lost the device meanwhile (it reopens)
  while ((status = (*camera)->grab(frame)) != drivers::GrabStatus::kOk) {
    if (status == drivers::GrabStatus::kEndOfStream)
      return fail(name, (*camera)->describe() + ": the stream ended before its first frame",
                  cameraFix(config));
    failed = failed || status == drivers::GrabStatus::kFailed;
    if (clock.now() - t0 >= timeouts.frame_ns)
      return fail(name,
                  (*camera)->describe() + ": opened, but no frame within " + ms(timeouts.frame_ns) +
                      (failed ? " (read errors: the device went away)" : ""),
                  config.camera.backend == "v4l2"
                      ? "check the cable and the USB port (a USB 2 port may lack the bandwidth: try fourcc "
                        "\"MJPG\" or a lower fps); close any other program using the camera"
                      : cameraFix(config));
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const rtos::TimeNs took = clock.now() - t0;
  // The camera file is for one image size; the unwarper and the route's
  // references assume it (V4L2 refuses another size at open already).
  const int want_w = config.firmware.camera.image_width;
  const int want_h = config.firmware.camera.image_height;
  const std::string size = std::to_string(frame.image.cols) + "x" + std::to_string(frame.image.rows);
  if (want_w > 0 && (frame.image.cols != want_w || frame.image.rows != want_h))
    return fail(name,
                (*camera)->describe() + ": frames are " + size + ", the camera file is for " +
                    std::to_string(want_w) + "x" + std::to_string(want_h),
                "use the camera file made for this camera (vigil calibrate-mirror --write-camera) or images "
                "of its size");
  std::string what = (*camera)->describe() + ": " + size + " frame after " + ms(took);
  for (const std::string& w : warnings) what += "; warning: " + w;
  return pass(name, what);
}

// ---------------------------------------------------------------------------
// Base

DoctorCheck checkPioneer(const drivers::hw::PioneerParams& params, std::int64_t sync_step_ns) {
  // SYNC0 and CLOSE on a port the running firmware uses would end its link
  // (the robot stops, then reconnects): never speak on a port in use.
  if (auto holder = heldByAnother(params.device))
    return fail("base", params.device + " is open in process " + *holder + ": a handshake would end its link",
                "stop it first (sudo systemctl stop vigil), then run vigil doctor again");
  drivers::hw::PioneerParams p = params;
  p.configure_rounds = 1;  // each baud once: a silent port fails after 5 steps
  p.sync_step_timeout_ns = sync_step_ns;
  p.reset_odometry = false;  // the check changes nothing on the robot
  const rtos::MonotonicClock clock;
  drivers::hw::PioneerBase base(p, clock);
  const rtos::TimeNs t0 = clock.now();
  if (auto r = base.configure(); !r)
    return fail("base", r.error().message + " (after " + ms(clock.now() - t0) + ")",
                "is the robot switched on, the cable on its serial port, and no other program on " +
                    p.device + " (sudo systemctl stop vigil; fuser -v " + p.device + ")?");
  const rtos::TimeNs took = clock.now() - t0;
  const drivers::hw::PioneerLinkInfo info = base.linkInfo();
  base.shutdown();  // STOP + CLOSE: the controller is left as it was found
  return pass("base", "Pioneer on " + p.device + ": SYNC0/1/2 answered in " + ms(took) + " by " +
                          info.name.data() + " (" + info.robot_class.data() + " " + info.subclass.data() +
                          "), CLOSE sent");
}

DoctorCheck checkAgilex(const drivers::hw::AgilexCanConfig& config, std::int64_t timeout_ns) {
  const std::string name = "base";
  const std::string& itf = config.interface;
  const std::string up = "sudo ip link set " + itf + " up type can bitrate 500000";
  const fs::path sys = fs::path("/sys/class/net") / itf;
  std::error_code ec;
  if (itf.empty() || itf.find('/') != std::string::npos || !fs::exists(sys, ec))
    return fail(name, "no network interface " + inQuotes(itf),
                "connect the CAN adapter and load its driver (gs_usb for USB adapters; mcp251x for a Pi "
                "HAT: dtoverlay=mcp2515-can0), check [base] interface (ip -details link), then " +
                    up);
  if (const std::string type = readFirstLine(sys / "type"); type != std::to_string(ARPHRD_CAN))
    return fail(name, itf + " is not a CAN interface (link type " + type + ")",
                "set [base] interface to the CAN adapter's (ip -details link show type can)");
  const unsigned long flags = std::strtoul(readFirstLine(sys / "flags").c_str(), nullptr, 16);
  if ((flags & IFF_UP) == 0)
    return fail(name, itf + " is down",
                up + " (at boot: a systemd-networkd .network file with [CAN] BitRate=500K)");
  // Listen only for the base's 0x211, which it sends at 10 Hz in every mode:
  // the check must not put the base into CAN control (0x421).
  drivers::hw::CanSocket socket;
  const std::array<canid_t, 1> ids = {drivers::hw::agilex::kIdSystemState};
  if (auto r = socket.open("agilex", itf, ids, /*error_frames=*/false); !r)
    return fail(name, r.error().message,
                "check that " + itf + " is a working CAN interface (ip -details link)");
  const rtos::MonotonicClock clock;
  const rtos::TimeNs t0 = clock.now();
  for (rtos::TimeNs left = timeout_ns; left > 0; left = timeout_ns - (clock.now() - t0)) {
    pollfd p{socket.fd(), POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(std::max<rtos::TimeNs>(1, left / 1'000'000))) <= 0) continue;
    can_frame frame{};
    drivers::hw::agilex::SystemState state;
    if (socket.read(frame) != drivers::hw::CanSocket::Io::kOk ||
        !drivers::hw::agilex::decodeSystemState(frame, state))
      continue;
    std::ostringstream what;
    what.precision(3);
    what << "AgileX on " << itf << ": status 0x211 after " << ms(clock.now() - t0) << ", battery "
         << state.battery_v << " V, control mode " << static_cast<int>(state.control_mode);
    using drivers::hw::agilex::VehicleState;
    if (state.vehicle_state == static_cast<std::uint8_t>(VehicleState::kEstop))
      return fail(name, what.str() + ": the e-stop is pressed", "release the base's e-stop");
    if (state.vehicle_state == static_cast<std::uint8_t>(VehicleState::kError))
      return fail(
          name,
          what.str() + ": the base reports an error (fault bits 0x" +
              [&] {
                std::ostringstream hex;
                hex << std::hex << static_cast<int>(state.fault_bits);
                return hex.str();
              }() +
              ")",
          "check the battery and the motors (bit 0x01: undervoltage); power-cycle the base");
    return pass(name, what.str());
  }
  return fail(name, "no status frame (0x211) on " + itf + " within " + ms(timeout_ns),
              "is the base switched on, its CAN cable on CAN_H/CAN_L with a 120 Ω termination, the bitrate "
              "500000? (ip -details -statistics link show " +
                  itf + ": bus-off, error counters)");
}

DoctorCheck checkBase(const RobotConfig& config, const DoctorTimeouts& timeouts) {
  if (config.base.backend == "pioneer") {
    if (auto problem = nodeProblem("base", config.pioneer.device, /*write=*/true,
                                   "plug in the USB-serial adapter, or set [base] device (ls -l "
                                   "/dev/serial/by-id/: those names survive re-plugging)",
                                   "dialout"))
      return *problem;
    return checkPioneer(config.pioneer, timeouts.sync_step_ns);
  }
  if (config.base.backend == "agilex") return checkAgilex(config.agilex, timeouts.can_status_ns);
  return pass("base", "simulated ([base] backend = " + inQuotes(config.base.backend) + ")");
}

// ---------------------------------------------------------------------------
// GPIO

namespace {

std::string gpioFix(const std::string& message, const std::string& role,
                    const drivers::hw::GpiodLineConfig& line) {
  const std::string key = "[gpio." + role + "]";
  switch (errnoIn(message, {ENOENT, ENODEV, EACCES, EPERM, EBUSY, EINVAL})) {
    case ENOENT:
    case ENODEV:
      return "no GPIO chip " + inQuotes(line.chip) +
             " here: gpiodetect lists the chips (a Pi 5's header is " + "gpiochip4); set " + key + " chip";
    case EACCES:
    case EPERM: {
      struct stat st {};
      const std::string node = line.chip.rfind("/dev/", 0) == 0 ? line.chip : "/dev/" + line.chip;
      const std::string group =
          ::stat(node.c_str(), &st) == 0 && st.st_gid != 0 ? groupName(st.st_gid) : "gpio";
      return addToGroup(group) + "; where /dev/gpiochip* is root's, a udev rule: SUBSYSTEM==\"gpio\", " +
             "KERNEL==\"gpiochip*\", GROUP=\"gpio\", MODE=\"0660\"";
    }
    case EBUSY:
      return "the line is in use: gpioinfo " + line.chip +
             " shows its consumer (vigil itself? sudo systemctl stop vigil)";
    case EINVAL:
      return "chip " + line.chip + " has no line " + std::to_string(line.offset) + ": gpioinfo " + line.chip +
             " lists its lines; set " + key + " line (a Pi's BCM number)";
    default:
      return "gpioinfo " + line.chip + " shows the line and its state";
  }
}

}  // namespace

std::vector<DoctorCheck> checkGpio(const RobotConfig& config) {
  if (config.gpio.backend == "sim") return {pass("gpio", "simulated buttons, lamps and siren")};
  if (config.gpio.backend != "gpiod")
    return {pass("gpio", "none configured ([gpio] backend = " + inQuotes(config.gpio.backend) +
                             ": no buttons, lamps or siren)")};
  using drivers::hw::GpiodConfig;
  using drivers::hw::GpiodLineConfig;
  std::vector<DoctorCheck> out;
  // One role at a time, through the driver itself: a copy of the
  // configuration with every other role unwired, configure() (requests the
  // line: outputs "off"), then the destructor releases it.
  auto check = [&](const std::string& role, bool output, auto select) {
    const std::string name = "gpio " + role;
    GpiodConfig one = config.gpiod;
    const GpiodLineConfig line = select(one);
    if (!line.wired()) {
      out.push_back(pass(name, "not wired (line = -1)"));
      return;
    }
    for (auto& l : one.buttons) l.offset = -1;
    for (auto& l : one.outputs) l.offset = -1;
    select(one) = line;
    drivers::hw::GpiodBackend gpio(one);
    const std::string where = line.chip + ":" + std::to_string(line.offset);
    if (auto r = gpio.configure(); !r) {
      out.push_back(fail(name, r.error().message, gpioFix(r.error().message, role, line)));
      return;
    }
    out.push_back(
        pass(name, where + (output ? " requested as an output (off)" : " requested for both-edge events") +
                       (line.active_low ? ", active-low" : "") + ", released"));
  };
  for (std::size_t i = 0; i < drivers::kGpioButtonCount; ++i)
    check(drivers::toString(static_cast<drivers::GpioButton>(i)), false,
          [i](GpiodConfig& c) -> GpiodLineConfig& { return c.buttons[i]; });
  for (std::size_t i = 0; i < drivers::kGpioOutputCount; ++i)
    check(drivers::toString(static_cast<drivers::GpioOutput>(i)), true,
          [i](GpiodConfig& c) -> GpiodLineConfig& { return c.outputs[i]; });
  return out;
}

// ---------------------------------------------------------------------------
// Gamepad

namespace {

// The names of evdev_joystick.hpp's index tables, for the fix text.
constexpr std::array<const char*, drivers::kJoystickAxes> kAxisNames = {
    "ABS_X", "ABS_Y", "ABS_Z", "ABS_RX", "ABS_RY", "ABS_RZ", "ABS_HAT0X", "ABS_HAT0Y"};
constexpr std::array<const char*, drivers::hw::kEvdevButtonCodes.size()> kButtonNames = {
    "BTN_SOUTH",  "BTN_EAST",    "BTN_NORTH",     "BTN_WEST",      "BTN_TL",        "BTN_TR",
    "BTN_SELECT", "BTN_START",   "BTN_MODE",      "BTN_THUMBL",    "BTN_THUMBR",    "BTN_TL2",
    "BTN_TR2",    "BTN_DPAD_UP", "BTN_DPAD_DOWN", "BTN_DPAD_LEFT", "BTN_DPAD_RIGHT"};

bool bitSet(std::span<const std::uint8_t> bits, unsigned bit) {
  return bit / 8U < bits.size() && ((static_cast<unsigned>(bits[bit / 8U]) >> (bit % 8U)) & 1U) != 0;
}

// The group of the first event node in `dir` this user may not read ("" if
// none): a pad searched by name is invisible when the nodes are not readable.
std::string unreadableEventGroup(const std::string& dir) {
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string file = entry.path().filename().string();
    if (file.rfind("event", 0) != 0) continue;
    struct stat st {};
    if (::stat(entry.path().c_str(), &st) == 0 &&
        ::faccessat(AT_FDCWD, entry.path().c_str(), R_OK, AT_EACCESS) != 0)
      return groupName(st.st_gid);
  }
  return {};
}

}  // namespace

std::string missingPadControls(const drivers::TeleopMapping& mapping, std::span<const std::uint8_t> abs_bits,
                               std::span<const std::uint8_t> key_bits) {
  std::string missing;
  auto add = [&](const std::string& what) { missing += (missing.empty() ? "" : ", ") + what; };
  auto axis = [&](const char* key, int index) {
    if (index < 0 || static_cast<std::size_t>(index) >= kAxisNames.size())
      add(std::string(key) + " = " + std::to_string(index) + " (no such axis index)");
    else if (!bitSet(abs_bits, drivers::hw::kEvdevAxisCodes[static_cast<std::size_t>(index)]))
      add(std::string(kAxisNames[static_cast<std::size_t>(index)]) + " (" + key + " = " +
          std::to_string(index) + ")");
  };
  auto button = [&](const char* key, int index) {
    if (index < 0 || static_cast<std::size_t>(index) >= kButtonNames.size())
      add(std::string(key) + " = " + std::to_string(index) + " (no evdev button has this index)");
    else if (!bitSet(key_bits, drivers::hw::kEvdevButtonCodes[static_cast<std::size_t>(index)]))
      add(std::string(kButtonNames[static_cast<std::size_t>(index)]) + " (" + key + " = " +
          std::to_string(index) + ")");
  };
  axis("axis_linear", mapping.axis_linear);
  axis("axis_angular", mapping.axis_angular);
  button("enable_button", mapping.enable_button);
  if (mapping.enable_turbo_button >= 0) button("enable_turbo_button", mapping.enable_turbo_button);
  return missing;
}

DoctorCheck checkGamepad(const RobotConfig& config) {
  const std::string name = "gamepad";
  if (config.joystick.backend == "scripted") return pass(name, "simulated (the scripted pad)");
  if (config.joystick.backend != "evdev")
    return pass(name, "none configured ([joystick] backend = " + inQuotes(config.joystick.backend) +
                          ": teaching needs a pad)");
  drivers::hw::EvdevConfig evdev = config.evdev;
  evdev.required = true;  // absent is what the check reports, whatever `vigil run` then does
  const bool by_name = evdev.path.empty();
  if (!by_name) {
    if (auto problem = nodeProblem(name, evdev.path, /*write=*/false,
                                   "plug the pad in, or set [joystick] device (ls -l /dev/input/by-id/: the "
                                   "*-event-joystick names survive re-plugging) or name",
                                   "input"))
      return *problem;
  }
  const rtos::MonotonicClock clock;
  drivers::hw::EvdevJoystick pad(evdev, clock);
  if (auto r = pad.configure(); !r) {
    if (!by_name) return fail(name, r.error().message, "is it a gamepad's event node? (evtest lists them)");
    if (const std::string group = unreadableEventGroup(evdev.search_dir); !group.empty())
      return fail(name, r.error().message + " (some of its event nodes are not readable by this user)",
                  addToGroup(group));
    return fail(name, r.error().message,
                "plug the pad in; its name must contain " + inQuotes(evdev.name) +
                    " (grep Name= /proc/bus/input/devices lists the names), or set [joystick] device");
  }
  const std::string path = pad.devicePath();
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    return fail(name, path + ": " + std::strerror(e), "plug the pad in again");
  }
  std::array<char, 256> pad_name{};
  std::array<std::uint8_t, (ABS_MAX + 8) / 8> abs_bits{};
  std::array<std::uint8_t, (KEY_MAX + 8) / 8> key_bits{};
  const bool read = ::ioctl(fd, EVIOCGNAME(pad_name.size() - 1), pad_name.data()) >= 0 &&
                    ::ioctl(fd, EVIOCGBIT(EV_ABS, abs_bits.size()), abs_bits.data()) >= 0 &&
                    ::ioctl(fd, EVIOCGBIT(EV_KEY, key_bits.size()), key_bits.data()) >= 0;
  const int e = errno;
  ::close(fd);
  if (!read)
    return fail(name, path + ": reading its axes and buttons: " + std::strerror(e),
                "is it an input event node? (evtest " + path + ")");
  const std::string who = inQuotes(pad_name.data()) + " at " + path;
  if (const std::string missing = missingPadControls(config.firmware.teleop, abs_bits, key_bits);
      !missing.empty())
    return fail(name, who + " lacks " + missing,
                "set [joystick] axis_linear, axis_angular and enable_button to controls it has (evtest " +
                    path + " lists them; the index tables are in docs/doctor.md)");
  return pass(name, who + ": has the mapping's axes and deadman button");
}

// ---------------------------------------------------------------------------
// Storage

namespace {

std::string makeFolderFix(const fs::path& dir) {
  return "sudo install -d -o vigil -g vigil " + dir.string() +
         " (the package creates /var/lib/vigil), or mkdir -p " + dir.string() +
         " as the user that runs vigil";
}

// Creates a file in `probe` and removes it; the cause and the fix when it
// cannot. `target` is the folder the firmware wants: `probe` itself, or a
// folder to be made below it (then making it is the fix, not opening up
// the parent).
std::optional<DoctorCheck> cannotCreateIn(const std::string& name, const fs::path& probe,
                                          const fs::path& target) {
  std::string templ = (probe / ".vigil-doctor-XXXXXX").string();
  const int fd = ::mkstemp(templ.data());
  if (fd >= 0) {
    ::close(fd);
    ::unlink(templ.c_str());
    return std::nullopt;
  }
  const int e = errno;
  const bool missing = probe != target;
  const std::string cause = (missing ? target.string() + " does not exist yet and " : std::string()) +
                            "cannot create a file in " + probe.string() + ": " + std::strerror(e);
  switch (e) {
    case EROFS:
      return fail(name, cause,
                  "use a folder on a writable filesystem ([robot] route_file / events_dir; /var/lib/vigil, "
                  "ReadWritePaths= in the unit)");
    case ENOSPC:
      return fail(name, cause, "free space on " + probe.string() + " (df -h " + probe.string() + ")");
    default:
      if (missing) return fail(name, cause, makeFolderFix(target));
      return fail(name, cause,
                  "give the user write access: sudo chown vigil: " + probe.string() +
                      " (the service's user), or point [robot] route_file / events_dir at a folder it owns");
  }
}

// `inner` is `outer` or a folder below it (both absolute, as the robot file
// resolves them).
bool within(const fs::path& inner, const fs::path& outer) {
  const fs::path a = inner.lexically_normal();
  const fs::path b = outer.lexically_normal();
  auto ai = a.begin();
  for (auto bi = b.begin(); bi != b.end(); ++bi, ++ai) {
    if (bi->empty()) continue;  // a trailing separator
    if (ai == a.end() || *ai != *bi) return false;
  }
  return true;
}

}  // namespace

DoctorCheck checkWritableDir(const std::string& name, const fs::path& dir, bool created_at_start) {
  std::error_code ec;
  const std::string not_dir_fix = "point [robot] route_file / events_dir into a folder";
  if (const auto st = fs::status(dir, ec); fs::exists(st)) {
    if (!fs::is_directory(st)) return fail(name, dir.string() + " is not a folder", not_dir_fix);
    if (auto problem = cannotCreateIn(name, dir, dir)) return *problem;
    return pass(name, dir.string() + " is writable");
  }
  if (!created_at_start)
    return fail(name,
                dir.string() + " does not exist (the route is written there; vigil run does not create it)",
                makeFolderFix(dir));
  fs::path parent = dir;
  while (parent.has_relative_path() && !fs::exists(parent, ec)) parent = parent.parent_path();
  if (!fs::is_directory(parent, ec))
    return fail(name, dir.string() + " cannot be created: " + parent.string() + " is not a folder",
                not_dir_fix);
  if (auto problem = cannotCreateIn(name, parent, dir)) return *problem;
  return pass(name, dir.string() + " is created at start (" + parent.string() + " is writable)");
}

std::vector<DoctorCheck> checkStorage(const RobotConfig& config) {
  const fs::path route_dir = config.firmware.route_file.parent_path();
  const fs::path& events_dir = config.firmware.events_dir;
  // EventLog::open() creates the events folder and its parents at start;
  // RouteWriter creates no folder: the route's exists at teach time only
  // when it is already there or is the events folder or one of its parents.
  const bool route_created = !events_dir.empty() && within(events_dir, route_dir);
  std::vector<DoctorCheck> out;
  out.push_back(checkWritableDir("route store", route_dir, route_created));
  if (events_dir.empty())
    out.push_back(
        pass("event log", "none configured ([robot] events_dir is empty: no event log, no alarm snapshots)"));
  else
    out.push_back(checkWritableDir("event log", events_dir, true));
  return out;
}

// ---------------------------------------------------------------------------
// Real time

namespace {

// systemd's resource values (systemd.exec "Process Properties"): a number,
// "infinity", a size with a 1024-based suffix for LimitMEMLOCK, "soft:hard"
// (the soft value is what the process may use). nullopt: not understood.
std::optional<std::uint64_t> parseLimit(std::string value, bool size) {
  if (const auto colon = value.find(':'); colon != std::string::npos) value.resize(colon);
  if (value == "infinity") return std::numeric_limits<std::uint64_t>::max();
  std::uint64_t scale = 1;
  if (size && !value.empty()) {
    static constexpr std::string_view kSuffixes = "KMGTPE";
    if (const auto at = kSuffixes.find(static_cast<char>(std::toupper(value.back())));
        at != std::string_view::npos) {
      scale = std::uint64_t{1} << (10 * (at + 1));
      value.pop_back();
    }
  }
  if (value.empty() || value.find_first_not_of("0123456789") != std::string::npos) return std::nullopt;
  return std::strtoull(value.c_str(), nullptr, 10) * scale;
}

std::string filesText(const std::vector<fs::path>& files) {
  std::string out;
  for (const fs::path& f : files) out += (out.empty() ? "" : " + ") + f.string();
  return out;
}

}  // namespace

std::vector<fs::path> serviceUnitFiles(const fs::path& root, const std::string& unit) {
  // systemd.unit(5), "Unit File Load Path" for the system manager.
  static constexpr std::array<const char*, 4> kDirs = {"etc/systemd/system", "run/systemd/system",
                                                       "lib/systemd/system", "usr/lib/systemd/system"};
  std::vector<fs::path> out;
  std::error_code ec;
  for (const char* dir : kDirs)
    if (fs::is_regular_file(root / dir / unit, ec)) {
      out.push_back(root / dir / unit);
      break;
    }
  if (out.empty()) return out;
  std::vector<fs::path> dropins;
  for (const char* dir : kDirs) {
    for (const auto& entry : fs::directory_iterator(root / dir / (unit + ".d"), ec)) {
      const fs::path& f = entry.path();
      if (f.extension() != ".conf" || !entry.is_regular_file(ec)) continue;
      const bool hidden = std::any_of(dropins.begin(), dropins.end(),
                                      [&](const fs::path& d) { return d.filename() == f.filename(); });
      if (!hidden) dropins.push_back(f);
    }
  }
  std::sort(dropins.begin(), dropins.end(),
            [](const fs::path& a, const fs::path& b) { return a.filename() < b.filename(); });
  out.insert(out.end(), dropins.begin(), dropins.end());
  return out;
}

ServiceGrants readServiceGrants(const std::vector<fs::path>& files) {
  ServiceGrants grants;
  for (const fs::path& file : files) {
    std::ifstream in(file);
    if (!in) continue;
    grants.files.push_back(file);
    bool in_service = false;
    std::string line, logical;
    while (std::getline(in, line)) {
      // A trailing backslash continues the line (systemd.syntax(7)).
      if (!line.empty() && line.back() == '\\') {
        line.back() = ' ';
        logical += line;
        continue;
      }
      logical += line;
      std::string entry = std::exchange(logical, {});
      const auto first = entry.find_first_not_of(" \t");
      if (first == std::string::npos || entry[first] == '#' || entry[first] == ';') continue;
      entry.erase(0, first);
      entry.erase(entry.find_last_not_of(" \t\r") + 1);
      if (entry.front() == '[') {
        in_service = entry == "[Service]";
        continue;
      }
      const auto eq = entry.find('=');
      if (!in_service || eq == std::string::npos) continue;
      std::string key = entry.substr(0, eq), value = entry.substr(eq + 1);
      key.erase(key.find_last_not_of(" \t") + 1);
      value.erase(0, std::min(value.size(), value.find_first_not_of(" \t")));
      if (key == "AmbientCapabilities") {
        // Each assignment adds to the set, an empty one empties it, a "~"
        // one means all but those listed.
        if (value.empty()) {
          grants.cap_sys_nice = grants.cap_ipc_lock = false;
          continue;
        }
        const bool inverted = value.front() == '~';
        std::istringstream names(inverted ? value.substr(1) : value);
        bool nice = false, lock = false;
        for (std::string name; names >> name;) {
          nice = nice || name == "CAP_SYS_NICE";
          lock = lock || name == "CAP_IPC_LOCK";
        }
        if (inverted) {
          grants.cap_sys_nice = !nice;
          grants.cap_ipc_lock = !lock;
        } else {
          grants.cap_sys_nice = grants.cap_sys_nice || nice;
          grants.cap_ipc_lock = grants.cap_ipc_lock || lock;
        }
      } else if (key == "LimitRTPRIO") {
        grants.rtprio = parseLimit(value, /*size=*/false);
      } else if (key == "LimitMEMLOCK") {
        grants.memlock = parseLimit(value, /*size=*/true);
      }
    }
  }
  return grants;
}

DoctorCheck checkRealtime(const RobotConfig& config, const ServiceGrants& service) {
  const std::string name = "realtime";
  if (!config.realtime) return pass(name, "not used ([tasks] realtime = false: lockstep simulation)");
  int priority = 0;
  for (const TaskEntry& t : taskTable(config.firmware.tasks)) priority = std::max(priority, t.priority);
  // As the firmware's tasks get it: a thread created SCHED_FIFO (RtTask
  // falls back to SCHED_OTHER and says why), here one that returns at once.
  rtos::RtTask task(rtos::RtTaskConfig{"vigil-doctor", priority, {}});
  const rtos::RtTaskStatus status = task.start([] {});
  task.join();
  rlimit rtprio{};
  ::getrlimit(RLIMIT_RTPRIO, &rtprio);
  const bool nice_cap = hasCapability(CAP_SYS_NICE);
  const bool limit_allows =
      rtprio.rlim_cur == RLIM_INFINITY || rtprio.rlim_cur >= static_cast<rlim_t>(priority);
  const std::string allowed_by =
      nice_cap ? std::string("CAP_SYS_NICE") : "RLIMIT_RTPRIO " + limitText(rtprio.rlim_cur);
  const std::string fifo = "SCHED_FIFO priority " + std::to_string(priority);
  if (status.realtime) return pass(name, fifo + " granted (" + allowed_by + ")");
  const std::string refused = fifo + " refused (" + std::strerror(status.sched_error) + ")";
  if (nice_cap || limit_allows)
    return fail(name, refused + " although " + allowed_by + " allows it: this cgroup has no real-time budget",
                "give the service's cgroup real-time time (cpu.rt_runtime_us; in a container: docker run "
                "--cpu-rt-runtime=950000 --ulimit rtprio=99) or run vigil outside it");
  const std::string lacking = "RLIMIT_RTPRIO is " + limitText(rtprio.rlim_cur) + " and no CAP_SYS_NICE";
  // A shell lacks what the unit gives the service: judge the service.
  const bool unit_allows =
      service.cap_sys_nice || (service.rtprio && *service.rtprio >= static_cast<std::uint64_t>(priority));
  if (unit_allows)
    return pass(name, fifo + " refused here (" + lacking + "), granted to the service by " +
                          filesText(service.files) +
                          (service.cap_sys_nice ? " (AmbientCapabilities=CAP_SYS_NICE)"
                                                : " (LimitRTPRIO=" + std::to_string(*service.rtprio) + ")"));
  return fail(
      name, refused + ": " + lacking,
      "LimitRTPRIO=" + std::to_string(priority) +
          " (or AmbientCapabilities=CAP_SYS_NICE) in vigil.service; in a shell: a line '@vigil - rtprio " +
          std::to_string(priority) + "' in /etc/security/limits.d/vigil.conf, log in again");
}

DoctorCheck checkMemoryLock(const RobotConfig& config, const ServiceGrants& service) {
  const std::string name = "memlock";
  if (!config.realtime) return pass(name, "not used ([tasks] realtime = false: lockstep simulation)");
  if (hasCapability(CAP_IPC_LOCK)) return pass(name, "mlockall allowed (CAP_IPC_LOCK)");
  rlimit limit{};
  ::getrlimit(RLIMIT_MEMLOCK, &limit);
  if (limit.rlim_cur == RLIM_INFINITY) return pass(name, "mlockall allowed (RLIMIT_MEMLOCK unlimited)");
  // The kernel's rule for MCL_CURRENT: everything the process maps counts
  // (VmSize), and this process maps at least the firmware's binary and
  // libraries; the tasks' stacks and frames come on top.
  const unsigned long long mapped_kib = std::strtoull(procStatus("VmSize").c_str(), nullptr, 10);
  const unsigned long long limit_kib = limit.rlim_cur / 1024;
  if (limit_kib > mapped_kib)
    return pass(name, "RLIMIT_MEMLOCK " + std::to_string(limit_kib) + " KiB, above the " +
                          std::to_string(mapped_kib) + " KiB this process maps (the tasks add their stacks)");
  const std::string lacking = "RLIMIT_MEMLOCK is " + std::to_string(limit_kib) + " KiB, this process maps " +
                              std::to_string(mapped_kib) + " KiB, and no CAP_IPC_LOCK";
  const bool unlimited = service.memlock && *service.memlock == std::numeric_limits<std::uint64_t>::max();
  if (service.cap_ipc_lock || unlimited || (service.memlock && *service.memlock / 1024 > mapped_kib))
    return pass(name, "mlockall would fail here (" + lacking + "), allowed to the service by " +
                          filesText(service.files) +
                          (service.cap_ipc_lock ? " (AmbientCapabilities=CAP_IPC_LOCK)"
                           : unlimited          ? " (LimitMEMLOCK=infinity)"
                                       : " (LimitMEMLOCK=" + std::to_string(*service.memlock) + ")"));
  return fail(
      name, "mlockall would fail: " + lacking,
      "LimitMEMLOCK=infinity (or AmbientCapabilities=CAP_IPC_LOCK) in vigil.service; in a shell: a line "
      "'@vigil - memlock unlimited' in /etc/security/limits.d/vigil.conf, log in again");
}

std::vector<DoctorCheck> runDoctor(const RobotConfig& config, const DoctorTimeouts& timeouts,
                                   const std::function<void(const DoctorCheck&)>& on_check,
                                   const ServiceGrants& service) {
  std::vector<DoctorCheck> out;
  auto add = [&](DoctorCheck c) {
    if (on_check) on_check(c);
    out.push_back(std::move(c));
  };
  add(checkCamera(config, timeouts));
  add(checkBase(config, timeouts));
  for (DoctorCheck& c : checkGpio(config)) add(std::move(c));
  add(checkGamepad(config));
  for (DoctorCheck& c : checkStorage(config)) add(std::move(c));
  add(checkRealtime(config, service));
  add(checkMemoryLock(config, service));
  return out;
}

}  // namespace vigil::app
