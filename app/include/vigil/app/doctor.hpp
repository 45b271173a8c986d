#pragma once
// `vigil doctor`: is every device the robot file names there and usable by
// this user, now? One check per device (per GPIO role, per directory), each
// a small function returning a DoctorCheck so that it can be tested alone;
// the command prints one line per check (formatCheck) and exits 1 when one
// failed (docs/doctor.md lists the checks and their fixes).
//
// The checks open the devices through the same drivers `vigil run` uses
// (app::makeCamera, PioneerBase, CanSocket, GpiodBackend, EvdevJoystick,
// rtos::RtTask), so "OK" means the firmware's own code opened it, and close
// them again: the Pioneer gets CLOSE after its handshake, each GPIO line is
// released (an output is requested "off", as at start), nothing moves.
//
// Every check is bounded in time: a device that is absent fails at once, one
// that is present but silent fails after its timeout (DoctorTimeouts, at most
// about 2 s each), so a missing robot never hangs the command.
//
// Causes and fixes come from the driver's own error line plus what the check
// can see itself: a device node that does not exist, or exists without
// permission for this user (the fix names the node's group), an interface
// that is down, a limit or capability the real-time threads lack.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "vigil/app/robot_config.hpp"
#include "vigil/drivers/hw/agilex_protocol.hpp"
#include "vigil/drivers/hw/pioneer_base.hpp"
#include "vigil/drivers/joystick.hpp"

namespace vigil::app {

struct DoctorCheck {
  std::string name;  // "camera", "base", "gpio teach", "gamepad", "route store", ...
  bool ok = false;
  std::string what;  // OK: what was found; FAIL: the cause
  std::string fix;   // FAIL: what to do about it
};

// "OK   <name>: <what>" or "FAIL <name>: <cause> — <fix>" (no newline).
std::string formatCheck(const DoctorCheck& check);

struct DoctorTimeouts {
  std::int64_t frame_ns = 2'000'000'000;       // camera: the first frame after open
  std::int64_t sync_step_ns = 200'000'000;     // Pioneer: per handshake step, once per baud (5: 1 s silent)
  std::int64_t can_status_ns = 1'000'000'000;  // AgileX: a 0x211 status frame (sent at 10 Hz)
};

// The configured camera delivers a frame within timeouts.frame_ns (sim: the
// world loads and renders one).
DoctorCheck checkCamera(const RobotConfig& config, const DoctorTimeouts& timeouts = {});

// The configured base answers: Pioneer (checkPioneer), AgileX (checkAgilex);
// the simulated ones say so.
DoctorCheck checkBase(const RobotConfig& config, const DoctorTimeouts& timeouts = {});
// ARCOS SYNC0/1/2 on `params.device` (each baud of PioneerBase::kBaudList
// once, `sync_step_ns` per step), then STOP + CLOSE.
DoctorCheck checkPioneer(const drivers::hw::PioneerParams& params, std::int64_t sync_step_ns);
// The interface exists, is a CAN interface, is up, and a 0x211 arrives
// within `timeout_ns`. Listens only: sends nothing to the base.
DoctorCheck checkAgilex(const drivers::hw::AgilexCanConfig& config, std::int64_t timeout_ns);

// One check per GPIO role: gpiod requests its line and releases it; an
// unwired role (line = -1), "sim" and "none" say so.
std::vector<DoctorCheck> checkGpio(const RobotConfig& config);

// The evdev pad opens (by device or by name) and has the axes and buttons
// the teleop mapping uses; "scripted" and "none" say so.
DoctorCheck checkGamepad(const RobotConfig& config);
// The controls `mapping` uses that the pad lacks ("" when it has them all):
// `abs_bits` and `key_bits` are the pad's EVIOCGBIT(EV_ABS / EV_KEY) bitmaps.
std::string missingPadControls(const drivers::TeleopMapping& mapping, std::span<const std::uint8_t> abs_bits,
                               std::span<const std::uint8_t> key_bits);

// A file can be created (and is removed again) in `dir`. When `dir` does not
// exist: OK if `created_at_start` (the firmware creates it) and its nearest
// existing parent is writable, else FAIL.
DoctorCheck checkWritableDir(const std::string& name, const std::filesystem::path& dir,
                             bool created_at_start);
// The route file's folder ("route store") and the event log's ("event log").
std::vector<DoctorCheck> checkStorage(const RobotConfig& config);

// What vigil.service gives the firmware beyond its user's own rights: doctor
// run from a shell (`sudo -u vigil vigil doctor`) lacks the unit's ambient
// capabilities and limits, so it reads them to judge real time for the
// service rather than for the shell.
struct ServiceGrants {
  std::vector<std::filesystem::path> files;  // the unit and drop-ins read, in order; empty: none found
  bool cap_sys_nice = false;                 // AmbientCapabilities= (merged over the files, "" resets)
  bool cap_ipc_lock = false;
  std::optional<std::uint64_t> rtprio;   // LimitRTPRIO= (the soft value)
  std::optional<std::uint64_t> memlock;  // LimitMEMLOCK= in bytes (soft; UINT64_MAX: infinity)
};
// The files systemd reads for `unit` under `root`, in the order it applies
// them: the unit file (the first of /etc, /run, /lib, /usr/lib/systemd/system
// that has it), then its drop-ins (`unit`.d/*.conf in those folders, sorted
// by name, a name in an earlier folder hiding the same name in a later one).
std::vector<std::filesystem::path> serviceUnitFiles(const std::filesystem::path& root = "/",
                                                    const std::string& unit = "vigil.service");
// The [Service] grants in `files`, later files overriding earlier ones as
// systemd does. Unreadable files are skipped.
ServiceGrants readServiceGrants(const std::vector<std::filesystem::path>& files);
// [tasks] realtime = true: a thread gets SCHED_FIFO at the task table's
// highest priority (a short-lived rtos::RtTask, as the firmware's tasks).
// Refused to this process but granted by `service` (not the service itself:
// a shell): OK, saying so.
DoctorCheck checkRealtime(const RobotConfig& config, const ServiceGrants& service = {});
// [tasks] realtime = true: mlockall(MCL_CURRENT | MCL_FUTURE) is allowed
// (CAP_IPC_LOCK, or RLIMIT_MEMLOCK above what the process maps). Judged
// from the limit, not tried: under the sanitizers mlockall is a no-op.
// As checkRealtime, the service's grants count when this process lacks them.
DoctorCheck checkMemoryLock(const RobotConfig& config, const ServiceGrants& service = {});

// Every check above for `config` (already valid: loadRobotConfig() and
// runMismatch() passed), in the order the command prints them; `on_check`
// sees each as it completes (the command prints while the next one runs).
// Real time is judged with `service`'s grants.
std::vector<DoctorCheck> runDoctor(const RobotConfig& config, const DoctorTimeouts& timeouts = {},
                                   const std::function<void(const DoctorCheck&)>& on_check = {},
                                   const ServiceGrants& service = {});

}  // namespace vigil::app
