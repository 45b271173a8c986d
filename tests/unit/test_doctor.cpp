// `vigil doctor` (app/doctor.hpp): one line per configured device, OK or the
// cause and the fix, exit 0 / 1 / 2. Here, without a robot: the simulated
// files pass; a robot file whose devices are absent fails each check with
// its own cause and fix, quickly; the Pioneer handshake answers from the
// ARCOS controller simulator on a pty and fails within its timeout on a
// silent one; a video camera delivers a frame; a bad file is exit 2.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <grp.h>
#include <linux/input.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli_runner.hpp"
#include "hardware_rig.hpp"
#include "test_data.hpp"
#include "vigil/app/doctor.hpp"
#include "vigil/app/robot_config.hpp"

namespace {

namespace fs = std::filesystem;
using vigil::app::DoctorCheck;

const fs::path kConfigDir = fs::path(VIGIL_SOURCE_DIR) / "config";

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

// The line of check `name` ("" when there is none).
std::string lineOf(const std::vector<std::string>& out, const std::string& name) {
  for (const std::string& l : out)
    if (l.rfind("OK   " + name + ":", 0) == 0 || l.rfind("FAIL " + name + ":", 0) == 0) return l;
  return {};
}

bool contains(const std::string& text, const std::string& needle) {
  return text.find(needle) != std::string::npos;
}

double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Every check line is OK, but for real time: this machine may not grant
// SCHED_FIFO or mlockall to an unprivileged user, which is the robot's
// business, not the simulation's.
void expectPassesButRealtime(const vigil::test::RunResult& r) {
  const auto out = lines(r.out);
  int failed = 0;
  for (const std::string& l : out) {
    if (l.rfind("vigil doctor: ", 0) == 0) continue;
    ASSERT_TRUE(l.rfind("OK   ", 0) == 0 || l.rfind("FAIL ", 0) == 0) << "not a check line: " << l;
    if (l.rfind("FAIL ", 0) == 0) {
      ++failed;
      EXPECT_TRUE(l.rfind("FAIL realtime:", 0) == 0 || l.rfind("FAIL memlock:", 0) == 0) << l;
    }
  }
  EXPECT_EQ(r.rc, failed == 0 ? 0 : 1) << r.out << r.err;
  for (const char* name :
       {"config", "camera", "base", "gpio", "gamepad", "route store", "event log", "realtime", "memlock"})
    EXPECT_NE(lineOf(out, name), "") << "no " << name << " line in\n" << r.out;
}

TEST(Doctor, SimulationFilesPassEveryCheckThatApplies) {
  const auto dir = vigil::test::scratchDir("doctor_sim");
  const auto t0 = std::chrono::steady_clock::now();
  const auto r = vigil::test::runVigil("doctor --config '" + (kConfigDir / "sim.toml").string() + "'", dir);
  std::printf("vigil doctor --config config/sim.toml: exit %d after %.2f s\n%s", r.rc, secondsSince(t0),
              r.out.c_str());
  // Lockstep: real time does not apply, so everything passes.
  EXPECT_EQ(r.rc, 0) << r.out << r.err;
  expectPassesButRealtime(r);
  const auto out = lines(r.out);
  EXPECT_TRUE(contains(lineOf(out, "camera"), "sim camera (office)")) << r.out;
  EXPECT_TRUE(contains(lineOf(out, "base"), "simulated")) << r.out;
  EXPECT_TRUE(contains(lineOf(out, "realtime"), "not used")) << r.out;
  EXPECT_TRUE(contains(r.out, "vigil doctor: ")) << r.out;

  // On threads, real time applies; whether this machine grants it is its own.
  const auto rt =
      vigil::test::runVigil("doctor --config '" + (kConfigDir / "sim-realtime.toml").string() + "'", dir);
  std::printf("vigil doctor --config config/sim-realtime.toml: exit %d\n%s", rt.rc, rt.out.c_str());
  expectPassesButRealtime(rt);
  const std::string realtime = lineOf(lines(rt.out), "realtime");
  EXPECT_TRUE(contains(realtime, "SCHED_FIFO priority 90")) << realtime;
  if (realtime.rfind("FAIL", 0) == 0) {
    EXPECT_TRUE(contains(realtime, "LimitRTPRIO=90") || contains(realtime, "cgroup")) << realtime;
  }
}

// A robot file whose every device is absent, as on a laptop.
std::string absentRobot(const fs::path& dir) {
  std::string gpio;
  const char* roles[] = {"teach", "patrol", "reset", "alarm_lamp", "fault_lamp", "siren"};
  for (int k = 0; k < 6; ++k)
    gpio += "[gpio." + std::string(roles[k]) +
            "]\nchip = \"no-such-chip\"\nline = " + std::to_string(k == 5 ? -1 : 17 + k) + "\n";
  return "[robot]\nname = \"absent\"\n"
         // /sys exists and refuses new files, even to root.
         "route_file = \"/sys/route.vgr\"\nevents_dir = \"" +
         (dir / "events").string() +
         "\"\n"
         "[tasks]\nrealtime = true\n"
         "[camera]\nbackend = \"v4l2\"\nfile = \"" +
         (kConfigDir / "cameras/catadioptric-example.toml").string() + "\"\ndevice = \"" +
         (dir / "no-such-video").string() +
         "\"\n"
         "[base]\nbackend = \"pioneer\"\ndevice = \"" +
         (dir / "no-such-tty").string() +
         "\"\n"
         "[joystick]\nbackend = \"evdev\"\ndevice = \"" +
         (dir / "no-such-event").string() +
         "\"\n"
         "[gpio]\nbackend = \"gpiod\"\n" +
         gpio;
}

TEST(Doctor, AbsentDevicesFailEachWithItsCauseAndFix) {
  const auto dir = vigil::test::scratchDir("doctor_absent");
  std::ofstream(dir / "robot.toml") << absentRobot(dir);
  const auto t0 = std::chrono::steady_clock::now();
  const auto r = vigil::test::runVigil("doctor --config '" + (dir / "robot.toml").string() + "'", dir);
  const double wall_s = secondsSince(t0);
  std::printf("vigil doctor (nothing there): exit %d after %.2f s\n%s", r.rc, wall_s, r.out.c_str());
  EXPECT_EQ(r.rc, 1) << r.out << r.err;
  EXPECT_EQ(r.err, "");
  EXPECT_LT(wall_s, 60.0) << "absent devices fail without waiting for them";
  const auto out = lines(r.out);
  EXPECT_EQ(lineOf(out, "config").rfind("OK   config: ", 0), 0u) << r.out;

  const std::string camera = lineOf(out, "camera");
  EXPECT_EQ(camera, "FAIL camera: " + (dir / "no-such-video").string() +
                        ": No such file or directory — plug the camera in, or set [camera] device (v4l2-ctl "
                        "--list-devices; /dev/v4l/by-id/... names stay the same across reboots)");
  const std::string base = lineOf(out, "base");
  EXPECT_EQ(base.rfind("FAIL base: " + (dir / "no-such-tty").string() + ": No such file or directory — ", 0),
            0u)
      << base;
  EXPECT_TRUE(contains(base, "plug in the USB-serial adapter, or set [base] device")) << base;
  // One line per GPIO role; the unwired siren says so.
  for (const char* role : {"teach", "patrol", "reset", "alarm_lamp", "fault_lamp"}) {
    const std::string gpio = lineOf(out, std::string("gpio ") + role);
    EXPECT_EQ(gpio.rfind("FAIL gpio " + std::string(role) + ": ", 0), 0u) << gpio;
    EXPECT_TRUE(contains(gpio, "open chip 'no-such-chip'")) << gpio;
    EXPECT_TRUE(contains(gpio, "— no GPIO chip \"no-such-chip\" here: gpiodetect lists the chips")) << gpio;
    EXPECT_TRUE(contains(gpio, "set [gpio." + std::string(role) + "] chip")) << gpio;
  }
  EXPECT_EQ(lineOf(out, "gpio siren"), "OK   gpio siren: not wired (line = -1)");
  const std::string pad = lineOf(out, "gamepad");
  EXPECT_EQ(pad.rfind("FAIL gamepad: " + (dir / "no-such-event").string() +
                          ": No such file or directory — plug "
                          "the pad in",
                      0),
            0u)
      << pad;
  const std::string route = lineOf(out, "route store");
  EXPECT_EQ(route.rfind("FAIL route store: cannot create a file in /sys: ", 0), 0u) << route;
  EXPECT_TRUE(contains(route, " — ")) << route;
  // The events folder does not exist yet: the event log creates it at start.
  EXPECT_EQ(lineOf(out, "event log"), "OK   event log: " + (dir / "events").string() +
                                          " is created at start (" + dir.string() + " is writable)");
  EXPECT_TRUE(contains(r.out, "failed\n")) << r.out;
}

TEST(Doctor, PioneerHandshakeAnswersFromTheControllerSimulator) {
  const auto dir = vigil::test::scratchDir("doctor_pioneer");
  vigil::test::ArcosController controller(dir);
  vigil::drivers::hw::PioneerParams params;
  params.device = controller.path();
  controller.run();
  const DoctorCheck c = vigil::app::checkPioneer(params, 200'000'000);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // STOP + CLOSE reach the controller
  controller.pause();
  std::printf("%s\n", vigil::app::formatCheck(c).c_str());
  EXPECT_TRUE(c.ok) << c.what;
  EXPECT_EQ(c.name, "base");
  EXPECT_TRUE(contains(c.what, "SYNC0/1/2 answered")) << c.what;
  EXPECT_TRUE(contains(c.what, "Vigil-sim (Pioneer p3at-sh)")) << c.what;
  // The controller saw the handshake and was closed again; nothing moved.
  const auto& counts = controller.sim().counts();
  EXPECT_EQ(counts.syncs[2], 1u);
  EXPECT_GE(counts.closes, 1u);
  EXPECT_FALSE(controller.sim().open());
  EXPECT_FALSE(controller.sim().motorsEnabled());
  EXPECT_EQ(counts.count(vigil::drivers::hw::arcos::Command::kEnable), 0u);
  EXPECT_EQ(counts.count(vigil::drivers::hw::arcos::Command::kSetO), 0u);
}

TEST(Doctor, ASilentSerialPortFailsWithinTheTimeout) {
  const auto dir = vigil::test::scratchDir("doctor_silent");
  vigil::test::ArcosController controller(dir);  // a pty nobody answers on: never stepped
  vigil::drivers::hw::PioneerParams params;
  params.device = controller.path();
  const auto t0 = std::chrono::steady_clock::now();
  const DoctorCheck c = vigil::app::checkPioneer(params, 200'000'000);
  const double wall_s = secondsSince(t0);
  std::printf("%s (%.2f s)\n", vigil::app::formatCheck(c).c_str(), wall_s);
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(contains(c.what, "no ARCOS controller answered SYNC0/1/2")) << c.what;
  EXPECT_TRUE(contains(c.fix, "is the robot switched on")) << c.fix;
  // Five bauds, one 200 ms step each: at least that, and it gives up (the
  // upper bound is loose: a loaded machine stretches every wait).
  EXPECT_GE(wall_s, 0.9);
  EXPECT_LT(wall_s, 30.0);
}

TEST(Doctor, APortAnotherProcessHoldsIsNotSpokenOn) {
  const auto dir = vigil::test::scratchDir("doctor_held");
  vigil::test::ArcosController controller(dir);
  // Another process with the port open, as the running service would have.
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t holder = ::fork();
  if (holder == 0) {
    const int fd = ::open(controller.path().c_str(), O_RDWR | O_NOCTTY);
    const char byte = fd >= 0 ? '1' : '0';
    if (::write(ready[1], &byte, 1) != 1) ::_exit(1);
    ::sleep(10);
    ::_exit(0);
  }
  char byte = '0';
  ASSERT_EQ(::read(ready[0], &byte, 1), 1);
  ASSERT_EQ(byte, '1');
  vigil::drivers::hw::PioneerParams params;
  params.device = controller.path();
  controller.run();
  const DoctorCheck c = vigil::app::checkPioneer(params, 200'000'000);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  controller.pause();
  ::kill(holder, SIGKILL);
  ::waitpid(holder, nullptr, 0);
  ::close(ready[0]);
  ::close(ready[1]);
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(contains(c.what, " is open in process " + std::to_string(holder) + " (")) << c.what;
  EXPECT_TRUE(contains(c.fix, "sudo systemctl stop vigil")) << c.fix;
  EXPECT_EQ(controller.sim().counts().packets, 0u) << "nothing was sent";
}

TEST(Doctor, AVideoCameraDeliversAFrameOfTheCameraFilesSize) {
  const auto dir = vigil::test::scratchDir("doctor_video");
  const std::string text = "[robot]\nroute_file = \"" + (dir / "route.vgr").string() +
                           "\"\n[camera]\nbackend = \"video\"\nfile = \"" +
                           (kConfigDir / "cameras/equirect-360.toml").string() + "\"\nvideo = \"" +
                           (dir / "clip.avi").string() + "\"\nrate = 15\nloop = true\n";
  vigil::test::writeClip(dir);  // the file must be there to parse
  auto config = vigil::app::parseRobotConfig(text, "robot.toml", dir);
  ASSERT_TRUE(config) << config.error().message;
  DoctorCheck c = vigil::app::checkCamera(*config);
  EXPECT_TRUE(c.ok) << vigil::app::formatCheck(c);
  EXPECT_TRUE(contains(c.what, ": 1024x512 frame after ")) << c.what;
  // A clip of another size than the camera file's.
  vigil::test::writeClip(dir, {640, 480});
  c = vigil::app::checkCamera(*config);
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(contains(c.what, "frames are 640x480, the camera file is for 1024x512")) << c.what;
  // No file at all: the driver's own line, with the key to fix.
  fs::remove(dir / "clip.avi");
  c = vigil::app::checkCamera(*config);
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(contains(c.fix, "check [camera] video")) << c.fix;
}

TEST(Doctor, AgilexNeedsAnExistingCanInterfaceThatIsUp) {
  vigil::drivers::hw::AgilexCanConfig can;
  can.interface = "nocan7";
  DoctorCheck c = vigil::app::checkAgilex(can, 200'000'000);
  EXPECT_FALSE(c.ok);
  EXPECT_EQ(c.what, "no network interface \"nocan7\"");
  EXPECT_TRUE(contains(c.fix, "sudo ip link set nocan7 up type can bitrate 500000")) << c.fix;
  // The loopback interface is there on every Linux, and is not CAN.
  can.interface = "lo";
  c = vigil::app::checkAgilex(can, 200'000'000);
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(contains(c.what, "lo is not a CAN interface (link type 772)")) << c.what;
}

TEST(Doctor, TheGamepadMustHaveTheMappingsAxesAndButtons) {
  std::array<std::uint8_t, (ABS_MAX + 8) / 8> abs{};
  std::array<std::uint8_t, (KEY_MAX + 8) / 8> keys{};
  auto set = [](auto& bits, unsigned code) { bits[code / 8] |= static_cast<std::uint8_t>(1U << (code % 8)); };
  set(abs, ABS_X);
  set(abs, ABS_Y);
  set(keys, BTN_SOUTH);
  vigil::drivers::TeleopMapping m;  // axis_linear 1 (ABS_Y), axis_angular 0 (ABS_X), enable_button 0
  EXPECT_EQ(vigil::app::missingPadControls(m, abs, keys), "");
  m.axis_angular = 3;   // the right stick
  m.enable_button = 4;  // LB
  EXPECT_EQ(vigil::app::missingPadControls(m, abs, keys),
            "ABS_RX (axis_angular = 3), BTN_TL (enable_button = 4)");
  m = {};
  m.enable_button = 20;
  EXPECT_EQ(vigil::app::missingPadControls(m, abs, keys),
            "enable_button = 20 (no evdev button has this index)");
}

TEST(Doctor, StorageFoldersMustTakeANewFile) {
  const auto dir = vigil::test::scratchDir("doctor_storage");
  DoctorCheck c = vigil::app::checkWritableDir("route store", dir, false);
  EXPECT_TRUE(c.ok) << c.what;
  EXPECT_EQ(c.what, dir.string() + " is writable");
  EXPECT_TRUE(fs::is_empty(dir)) << "the probe file is removed";
  // Missing: fine when the firmware creates it, else the fix creates it.
  c = vigil::app::checkWritableDir("event log", dir / "a" / "b", true);
  EXPECT_TRUE(c.ok) << c.what;
  EXPECT_FALSE(fs::exists(dir / "a")) << "the check creates nothing";
  c = vigil::app::checkWritableDir("route store", dir / "a", false);
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(contains(c.fix, "sudo install -d -o vigil -g vigil " + (dir / "a").string())) << c.fix;
  // A file where the folder should be.
  std::ofstream(dir / "file") << "x";
  c = vigil::app::checkWritableDir("route store", dir / "file", false);
  EXPECT_FALSE(c.ok);
  EXPECT_EQ(c.what, (dir / "file").string() + " is not a folder");
  c = vigil::app::checkWritableDir("event log", dir / "file" / "events", true);
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(contains(c.what, "is not a folder")) << c.what;

  // The route's folder is made at start when it is the events folder's parent.
  auto config =
      vigil::app::parseRobotConfig("[robot]\nroute_file = \"" + (dir / "new" / "route.vgr").string() +
                                       "\"\nevents_dir = \"" + (dir / "new" / "events").string() + "\"\n",
                                   "robot.toml", dir);
  ASSERT_TRUE(config) << config.error().message;
  auto storage = vigil::app::checkStorage(*config);
  ASSERT_EQ(storage.size(), 2u);
  EXPECT_TRUE(storage[0].ok) << storage[0].what;
  EXPECT_TRUE(storage[1].ok) << storage[1].what;
  config->firmware.events_dir = dir / "elsewhere";
  storage = vigil::app::checkStorage(*config);
  EXPECT_FALSE(storage[0].ok);
  EXPECT_TRUE(contains(storage[0].what, "does not exist")) << storage[0].what;
}

// Runs `check` as an unprivileged user (root passes every permission
// check): in this process when it is one, else in a child that drops root
// for nobody and sends the result back through a pipe.
DoctorCheck unprivileged(const std::function<DoctorCheck()>& check) {
  if (::geteuid() != 0) return check();
  int fds[2];
  EXPECT_EQ(::pipe(fds), 0);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(fds[0]);
    if (::setgroups(0, nullptr) != 0 || ::setgid(65534) != 0 || ::setuid(65534) != 0) ::_exit(3);
    const DoctorCheck c = check();
    const std::string text = std::string(c.ok ? "1" : "0") + c.what + "\n" + c.fix;
    const ssize_t written = ::write(fds[1], text.data(), text.size());
    ::_exit(written == static_cast<ssize_t>(text.size()) ? 0 : 4);
  }
  ::close(fds[1]);
  std::string text;
  std::array<char, 512> buffer{};
  for (ssize_t n; (n = ::read(fds[0], buffer.data(), buffer.size())) > 0;)
    text.append(buffer.data(), static_cast<std::size_t>(n));
  ::close(fds[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "the unprivileged child failed: " << status;
  DoctorCheck c;
  const std::size_t newline = text.find('\n');
  if (text.empty() || newline == std::string::npos) return c;
  c.ok = text[0] == '1';
  c.what = text.substr(1, newline - 1);
  c.fix = text.substr(newline + 1);
  return c;
}

TEST(Doctor, PermissionProblemsNameTheGroupOrTheUdevRuleToAdd) {
  const auto dir = vigil::test::scratchDir("doctor_permissions");
  fs::permissions(dir, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                           fs::perms::others_read | fs::perms::others_exec);
  auto base = [&](const fs::path& device) {
    vigil::app::RobotConfig config;
    config.base.backend = "pioneer";
    config.pioneer.device = device.string();
    return unprivileged([config] { return vigil::app::checkBase(config); });
  };
  // Nobody may open it: joining its group would not help.
  std::ofstream(dir / "closed-tty") << "";
  ::chmod((dir / "closed-tty").c_str(), 0);
  DoctorCheck c = base(dir / "closed-tty");
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(contains(c.what, "closed-tty: Permission denied (owner ")) << c.what;
  EXPECT_TRUE(contains(c.fix, "a udev rule giving the device group dialout and MODE=\"0660\"")) << c.fix;
  // Its group may: join the group.
  if (const group* dialout = ::getgrnam("dialout");
      dialout != nullptr &&
      ::chown((dir / "closed-tty").c_str(), static_cast<uid_t>(-1), dialout->gr_gid) == 0) {
    ::chmod((dir / "closed-tty").c_str(), 0060);
    c = base(dir / "closed-tty");
    EXPECT_FALSE(c.ok);
    EXPECT_TRUE(contains(c.what, "group dialout, mode 60)")) << c.what;
    EXPECT_TRUE(contains(c.fix, "add the user to group dialout (sudo usermod -aG dialout $USER")) << c.fix;
  }
  // A folder this user may not write: open it up; one that is to be made
  // below it: make it.
  const fs::path closed = dir / "closed";
  fs::create_directory(closed);
  ::chmod(closed.c_str(), 0555);
  c = unprivileged([&] { return vigil::app::checkWritableDir("route store", closed, false); });
  EXPECT_FALSE(c.ok);
  EXPECT_EQ(c.what, "cannot create a file in " + closed.string() + ": Permission denied");
  EXPECT_TRUE(contains(c.fix, "sudo chown vigil: " + closed.string())) << c.fix;
  c = unprivileged([&] { return vigil::app::checkWritableDir("event log", closed / "events", true); });
  EXPECT_FALSE(c.ok);
  EXPECT_EQ(c.what, (closed / "events").string() + " does not exist yet and cannot create a file in " +
                        closed.string() + ": Permission denied");
  EXPECT_TRUE(contains(c.fix, "sudo install -d -o vigil -g vigil " + (closed / "events").string())) << c.fix;
  ::chmod(closed.c_str(), 0755);
}

TEST(Doctor, RealTimeIsCheckedOnlyWhereItIsUsed) {
  auto config = vigil::app::parseRobotConfig(
      "[robot]\nroute_file = \"/tmp/r.vgr\"\n[tasks]\nrealtime = false\n", "robot.toml", "/tmp");
  ASSERT_TRUE(config) << config.error().message;
  EXPECT_TRUE(vigil::app::checkRealtime(*config).ok);
  EXPECT_TRUE(vigil::app::checkMemoryLock(*config).ok);
  config->realtime = true;
  // Granted or not is this machine's; either way one line that says which.
  const DoctorCheck rt = vigil::app::checkRealtime(*config);
  std::printf("%s\n%s\n", vigil::app::formatCheck(rt).c_str(),
              vigil::app::formatCheck(vigil::app::checkMemoryLock(*config)).c_str());
  EXPECT_TRUE(contains(rt.what, "SCHED_FIFO priority 90")) << rt.what;
  if (!rt.ok) {
    EXPECT_FALSE(rt.fix.empty());
  }
}

void writeFile(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << text;
}

TEST(Doctor, ServiceUnitFilesInSystemdsOrder) {
  const fs::path root = vigil::test::scratchDir("doctor_unit_files");
  EXPECT_TRUE(vigil::app::serviceUnitFiles(root).empty());  // not installed: nothing to read
  writeFile(root / "lib/systemd/system/vigil.service", "[Service]\n");
  writeFile(root / "lib/systemd/system/vigil.service.d/10-site.conf", "[Service]\n");
  writeFile(root / "lib/systemd/system/vigil.service.d/05-board.conf", "[Service]\n");
  writeFile(root / "lib/systemd/system/vigil.service.d/notes.txt", "not a drop-in\n");
  writeFile(root / "etc/systemd/system/vigil.service.d/10-site.conf", "[Service]\n");  // hides lib's
  const std::vector<fs::path> expected = {root / "lib/systemd/system/vigil.service",
                                          root / "lib/systemd/system/vigil.service.d/05-board.conf",
                                          root / "etc/systemd/system/vigil.service.d/10-site.conf"};
  EXPECT_EQ(vigil::app::serviceUnitFiles(root), expected);
  // A unit file in /etc replaces the package's.
  writeFile(root / "etc/systemd/system/vigil.service", "[Service]\n");
  EXPECT_EQ(vigil::app::serviceUnitFiles(root).front(), root / "etc/systemd/system/vigil.service");
}

TEST(Doctor, ServiceGrantsAreReadAsSystemdAppliesThem) {
  // The package's unit: both capabilities, RT priority to 95, memory unlocked.
  const fs::path unit = fs::path(VIGIL_SOURCE_DIR) / "packaging" / "vigil.service";
  auto grants = vigil::app::readServiceGrants({unit});
  ASSERT_EQ(grants.files.size(), 1u);
  EXPECT_TRUE(grants.cap_sys_nice);
  EXPECT_TRUE(grants.cap_ipc_lock);
  EXPECT_EQ(grants.rtprio, 95u);
  EXPECT_EQ(grants.memlock, std::numeric_limits<std::uint64_t>::max());

  // A drop-in that takes them away again, with systemd's syntax around it.
  const fs::path dir = vigil::test::scratchDir("doctor_grants");
  writeFile(dir / "strict.conf",
            "# a site's override\n[Unit]\nLimitRTPRIO=99\n\n[Service]\n; the capabilities reset\n"
            "AmbientCapabilities=\nLimitMEMLOCK = 64M:128M\nLimitRTPRIO=10:20\n");
  grants = vigil::app::readServiceGrants({unit, dir / "strict.conf", dir / "missing.conf"});
  EXPECT_EQ(grants.files.size(), 2u);  // the unreadable one skipped
  EXPECT_FALSE(grants.cap_sys_nice);
  EXPECT_FALSE(grants.cap_ipc_lock);
  EXPECT_EQ(grants.rtprio, 10u);  // the soft value; [Unit]'s line is not the service's
  EXPECT_EQ(grants.memlock, 64u << 20);

  writeFile(
      dir / "more.conf",
      "[Service]\nAmbientCapabilities=CAP_NET_RAW \\\n  CAP_IPC_LOCK\nAmbientCapabilities=~CAP_IPC_LOCK\n"
      "LimitRTPRIO=\n");
  grants = vigil::app::readServiceGrants({dir / "more.conf"});
  EXPECT_TRUE(grants.cap_sys_nice);  // all but CAP_IPC_LOCK
  EXPECT_FALSE(grants.cap_ipc_lock);
  EXPECT_FALSE(grants.rtprio.has_value());  // reset: systemd's default
}

TEST(Doctor, RealTimeIsJudgedForTheServiceWhenTheShellLacksIt) {
  auto config = vigil::app::parseRobotConfig("[robot]\nroute_file = \"/tmp/r.vgr\"\n", "robot.toml", "/tmp");
  ASSERT_TRUE(config) << config.error().message;
  config->realtime = true;
  const auto packaged =
      vigil::app::readServiceGrants({fs::path(VIGIL_SOURCE_DIR) / "packaging" / "vigil.service"});
  const vigil::app::ServiceGrants none;

  const DoctorCheck shell_rt = unprivileged([&] { return vigil::app::checkRealtime(*config, none); });
  const DoctorCheck service_rt = unprivileged([&] { return vigil::app::checkRealtime(*config, packaged); });
  std::printf("without the unit: %s\nwith the unit: %s\n", shell_rt.what.c_str(), service_rt.what.c_str());
  EXPECT_TRUE(service_rt.ok) << service_rt.what;
  if (!shell_rt.ok && !contains(shell_rt.what, "cgroup")) {
    EXPECT_TRUE(contains(service_rt.what, "refused here (RLIMIT_RTPRIO is")) << service_rt.what;
    EXPECT_TRUE(contains(service_rt.what, "granted to the service by")) << service_rt.what;
    EXPECT_TRUE(contains(service_rt.what, "packaging/vigil.service (AmbientCapabilities=CAP_SYS_NICE)"))
        << service_rt.what;
  }
  // A priority limit below the task table's 90 does not grant it.
  vigil::app::ServiceGrants low;
  low.files = packaged.files;
  low.rtprio = 50;
  const DoctorCheck low_rt = unprivileged([&] { return vigil::app::checkRealtime(*config, low); });
  EXPECT_EQ(low_rt.ok, shell_rt.ok) << low_rt.what;

  const DoctorCheck shell_lock = unprivileged([&] { return vigil::app::checkMemoryLock(*config, none); });
  const DoctorCheck service_lock =
      unprivileged([&] { return vigil::app::checkMemoryLock(*config, packaged); });
  std::printf("without the unit: %s\nwith the unit: %s\n", shell_lock.what.c_str(),
              service_lock.what.c_str());
  EXPECT_TRUE(service_lock.ok) << service_lock.what;
  if (!shell_lock.ok) {
    EXPECT_TRUE(contains(service_lock.what, "mlockall would fail here")) << service_lock.what;
    EXPECT_TRUE(contains(service_lock.what, "(AmbientCapabilities=CAP_IPC_LOCK)")) << service_lock.what;
    // 64 KiB is less than any process maps.
    vigil::app::ServiceGrants small;
    small.files = packaged.files;
    small.memlock = 64u << 10;
    EXPECT_FALSE(unprivileged([&] { return vigil::app::checkMemoryLock(*config, small); }).ok);
  }
}

TEST(Doctor, ABadConfigurationIsOneLineAndExit2) {
  const auto dir = vigil::test::scratchDir("doctor_bad");
  std::ofstream(dir / "bad.toml") << "[robot]\nroute_file = \"r.vgr\"\nno_such_key = 1\n";
  vigil::test::expectBadInput(
      vigil::test::runVigil("doctor --config '" + (dir / "bad.toml").string() + "'", dir), "no_such_key");
  vigil::test::expectBadInput(
      vigil::test::runVigil("doctor --config '" + (dir / "missing.toml").string() + "'", dir),
      "missing.toml");
  // Valid TOML that `vigil run` refuses: a real base with the scripted pad.
  std::string mixed = absentRobot(dir);
  mixed.replace(mixed.find("backend = \"evdev\""), 17, "backend = \"scripted\"");
  mixed.replace(mixed.find("device = \"" + (dir / "no-such-event").string() + "\"\n"),
                11 + (dir / "no-such-event").string().size() + 1, "");
  std::ofstream(dir / "mixed.toml") << mixed;
  vigil::test::expectBadInput(
      vigil::test::runVigil("doctor --config '" + (dir / "mixed.toml").string() + "'", dir),
      "[joystick] backend = \"scripted\" is simulated");
  const auto r = vigil::test::runVigil("doctor --config '" + (dir / "mixed.toml").string() + "'", dir);
  EXPECT_EQ(r.out, "") << "no check runs on a refused file";
}

TEST(Doctor, LinesReadOkOrFailWithTheFix) {
  EXPECT_EQ(vigil::app::formatCheck({"base", true, "simulated", ""}), "OK   base: simulated");
  EXPECT_EQ(vigil::app::formatCheck({"base", false, "no answer", "switch it on"}),
            "FAIL base: no answer — switch it on");
}

}  // namespace
