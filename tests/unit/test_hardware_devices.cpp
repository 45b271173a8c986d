// The firmware on the robot's own devices (app::HardwareDevices): a robot
// file naming a Pioneer base, here the ARCOS controller simulator on a real
// pty, and a video-replay camera. HardwareDevices makes and starts each
// device; `vigil run` on them starts, stays IDLE, and at the end of its
// duration stops in order (the shutdown line in the event log, STOP and
// CLOSE seen by the controller); a device that is not there is one error
// line and exit 2; a mix of simulated and real devices is refused.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli_runner.hpp"
#include "hardware_rig.hpp"
#include "test_data.hpp"
#include "vigil/app/hardware.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/app/runtime.hpp"
#include "vigil/drivers/hw/arcos_simulator.hpp"
#include "vigil/rtos/clock.hpp"

namespace {

namespace fs = std::filesystem;
namespace arcos = vigil::drivers::hw::arcos;

const fs::path kConfigDir = fs::path(VIGIL_SOURCE_DIR) / "config";

std::string robotFile(const fs::path& dir, const std::string& base_device, const std::string& extra = "") {
  return "[robot]\nname = \"hw-test\"\nroute_file = \"" + (dir / "route.vgr").string() +
         "\"\nevents_dir = \"" + (dir / "events").string() +
         "\"\n"
         "[tasks]\nrealtime = true\n"
         "[camera]\nbackend = \"video\"\nfile = \"" +
         (kConfigDir / "cameras/equirect-360.toml").string() + "\"\nvideo = \"" +
         (dir / "clip.avi").string() +
         "\"\nrate = 15\nloop = true\n"
         "[base]\nbackend = \"pioneer\"\ndevice = \"" +
         base_device + "\"\nbaud = 38400\n" +
         "[joystick]\nbackend = \"none\"\n"
         "[gpio]\nbackend = \"none\"\n" +
         extra;
}

using Controller = vigil::test::ArcosController;
using vigil::test::writeClip;

std::vector<nlohmann::json> events(const fs::path& log) {
  std::vector<nlohmann::json> out;
  std::ifstream in(log);
  for (std::string line; std::getline(in, line);) out.push_back(nlohmann::json::parse(line));
  return out;
}

TEST(HardwareDevices, MakesAndStartsTheConfiguredDevicesAndStopsThemInOrder) {
  const auto dir = vigil::test::scratchDir("hardware_devices");
  writeClip(dir);
  Controller controller(dir);
  auto config = vigil::app::parseRobotConfig(robotFile(dir, controller.path()), "robot.toml", dir);
  ASSERT_TRUE(config) << config.error().message;
  ASSERT_TRUE(config->realBase());
  EXPECT_EQ(vigil::app::hardwareMismatch(*config), "");

  const vigil::rtos::MonotonicClock clock;
  controller.run();
  auto hw = vigil::app::HardwareDevices::create(*config, clock);
  // configure() waits for the SYNC replies only: OPEN and ENABLE reach the
  // controller's next steps.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  controller.pause();
  ASSERT_TRUE(hw) << hw.error().message;
  // The base handshook and is enabled; the camera replays; no pad, no GPIO.
  ASSERT_NE((*hw)->pioneer(), nullptr);
  EXPECT_TRUE((*hw)->pioneer()->linked());
  EXPECT_EQ((*hw)->base().state(), vigil::drivers::LifecycleState::kActive);
  EXPECT_TRUE(controller.sim().open());
  EXPECT_TRUE(controller.sim().motorsEnabled());
  const vigil::app::FirmwareDevices d = (*hw)->devices();
  EXPECT_NE(d.camera, nullptr);
  EXPECT_EQ(d.base, &(*hw)->base());
  EXPECT_EQ(d.joystick, nullptr);
  EXPECT_EQ(d.outputs, nullptr);
  EXPECT_EQ(d.buttons, nullptr);
  EXPECT_NE((*hw)->describe().find("pioneer"), std::string::npos) << (*hw)->describe();
  vigil::drivers::CameraFrame frame;
  vigil::drivers::GrabStatus status = vigil::drivers::GrabStatus::kNoFrame;
  for (int i = 0; i < 200 && status != vigil::drivers::GrabStatus::kOk; ++i) {
    status = d.camera->grab(frame);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(status, vigil::drivers::GrabStatus::kOk);
  EXPECT_EQ(frame.image.cols, 1024);

  // The firmware's io task services the pad (evdev reads its events there),
  // as it services the base's link.
  struct CountingPad final : vigil::drivers::Joystick {
    vigil::Expected<void> configure() override { return {}; }
    vigil::Expected<void> activate() override { return {}; }
    vigil::Expected<void> deactivate() override { return {}; }
    vigil::drivers::LifecycleState state() const override { return vigil::drivers::LifecycleState::kActive; }
    bool latest(vigil::drivers::JoystickState&) const override { return false; }
    void service(std::int64_t now_ns) override {
      ++calls;
      last_ns = now_ns;
    }
    int calls = 0;
    std::int64_t last_ns = 0;
  } pad;
  {
    vigil::app::FirmwareDevices with_pad = d;
    with_pad.joystick = &pad;
    auto fw = vigil::app::Firmware::create(config->firmware, with_pad);
    ASSERT_TRUE(fw) << fw.error().message;
    controller.run();
    (*fw)->io(clock.now());
    (*fw)->io(clock.now() + 50'000'000);
    controller.pause();
    EXPECT_EQ(pad.calls, 2);
    EXPECT_GT(pad.last_ns, 0);
  }

  // The ordered end: motors off, STOP, CLOSE.
  controller.run();
  (*hw)->stop();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  controller.pause();
  EXPECT_FALSE(controller.sim().open());
  EXPECT_FALSE(controller.sim().motorsEnabled());
  EXPECT_GE(controller.sim().counts().closes, 1u);
  EXPECT_GE(controller.sim().counts().count(arcos::Command::kStop), 1u);
}

TEST(HardwareDevices, VigilRunOnAPioneerStaysIdleAndStopsInOrderAtTheEnd) {
  const auto dir = vigil::test::scratchDir("hardware_run");
  writeClip(dir);
  Controller controller(dir);
  std::ofstream(dir / "robot.toml") << robotFile(dir, controller.path());
  controller.run();
  const auto t0 = std::chrono::steady_clock::now();
  const auto r =
      vigil::test::runVigil("run --config '" + (dir / "robot.toml").string() + "' --duration 3", dir);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  controller.pause();
  std::printf("vigil run: exit %d after %.2f s wall\n%s", r.rc, wall_s, r.out.c_str());
  ASSERT_EQ(r.rc, 0) << r.out << r.err;
  EXPECT_LT(wall_s, 60.0) << "--duration 3 did not end the run";
  EXPECT_NE(r.out.find("final state IDLE"), std::string::npos) << r.out;
  // Nothing moved it out of IDLE; the last line is the ordered end.
  const auto log = events(dir / "events" / "events.jsonl");
  ASSERT_FALSE(log.empty());
  for (const auto& e : log)
    if (e["kind"] == "transition") ADD_FAILURE() << "a transition in an idle run: " << e.dump();
  EXPECT_EQ(log.back()["kind"], "shutdown");
  EXPECT_EQ(log.back()["detail"], "duration reached");
  // The controller saw the handshake, the motors enabled, and STOP + CLOSE at the end.
  const auto& counts = controller.sim().counts();
  EXPECT_GE(counts.opens, 1u);
  EXPECT_GE(counts.count(arcos::Command::kEnable), 1u);
  EXPECT_GE(counts.count(arcos::Command::kStop), 1u);
  EXPECT_GE(counts.closes, 1u);
  EXPECT_FALSE(controller.sim().open());
  EXPECT_GE(counts.sips, 20u) << "SIPs at 10 Hz for 3 s";
}

TEST(HardwareDevices, AMissingDeviceIsOneLineAndExit2) {
  const auto dir = vigil::test::scratchDir("hardware_missing");
  writeClip(dir);
  std::ofstream(dir / "robot.toml") << robotFile(dir, "/dev/no-such-tty");
  // The file is fine without its devices...
  const auto check = vigil::test::runVigil("config check '" + (dir / "robot.toml").string() + "'", dir);
  EXPECT_EQ(check.rc, 0) << check.err;
  // ... the run names the device and the key.
  vigil::test::expectBadInput(
      vigil::test::runVigil("run --config '" + (dir / "robot.toml").string() + "' --duration 3", dir),
      "[base] backend = \"pioneer\", device /dev/no-such-tty: ");
  // A V4L2 camera that is not plugged in.
  std::string v4l2 = robotFile(dir, "/dev/no-such-tty");
  v4l2.replace(v4l2.find("backend = \"video\""), 17, "backend = \"v4l2\"");
  v4l2.replace(v4l2.find("video = \""), 0, "device = \"/dev/no-such-video\"\n#");
  v4l2.replace(v4l2.find("rate = 15\nloop = true\n"), 22, "");
  std::ofstream(dir / "v4l2.toml") << v4l2;
  vigil::test::expectBadInput(
      vigil::test::runVigil("run --config '" + (dir / "v4l2.toml").string() + "' --duration 3", dir),
      "v4l2.toml: [camera] backend \"v4l2\": v4l2 camera /dev/no-such-video: ");

  // A pad that must be there and is not: after the base's handshake.
  Controller controller(dir);
  auto config = vigil::app::parseRobotConfig(robotFile(dir, controller.path()), "robot.toml", dir);
  ASSERT_TRUE(config) << config.error().message;
  config->joystick.backend = "evdev";
  config->evdev.path = (dir / "no-such-event").string();
  config->evdev.required = true;
  const vigil::rtos::MonotonicClock clock;
  controller.run();
  auto hw = vigil::app::HardwareDevices::create(*config, clock);
  controller.pause();
  ASSERT_FALSE(hw);
  EXPECT_NE(hw.error().message.find("[joystick] backend = \"evdev\", device " + config->evdev.path + ": "),
            std::string::npos)
      << hw.error().message;

  // GPIO lines on a chip that is not there, after the base's handshake.
  config->joystick.backend = "none";
  config->gpio.backend = "gpiod";
  const char* roles[] = {"teach", "patrol", "reset", "alarm_lamp", "fault_lamp", "siren"};
  std::string gpio = robotFile(dir, controller.path());
  gpio.replace(gpio.find("[gpio]\nbackend = \"none\"\n"), 24, "[gpio]\nbackend = \"gpiod\"\n");
  for (int k = 0; k < 6; ++k)
    gpio +=
        "[gpio." + std::string(roles[k]) + "]\nchip = \"no-such-chip\"\nline = " + std::to_string(k) + "\n";
  config = vigil::app::parseRobotConfig(gpio, "robot.toml", dir);
  ASSERT_TRUE(config) << config.error().message;
  controller.run();
  hw = vigil::app::HardwareDevices::create(*config, clock);
  controller.pause();
  ASSERT_FALSE(hw);
  EXPECT_NE(hw.error().message.find("[gpio] backend = \"gpiod\": "), std::string::npos) << hw.error().message;
  EXPECT_NE(hw.error().message.find("no-such-chip"), std::string::npos) << hw.error().message;

  // An AgileX base on a CAN interface that is not there.
  std::string can = robotFile(dir, "x");
  can.replace(can.find("backend = \"pioneer\"\ndevice = \"x\"\nbaud = 38400\n"), 46,
              "backend = \"agilex\"\ninterface = \"nocan7\"\n");
  can.replace(can.find("realtime = true\n"), 16, "realtime = true\nio_hz = 50\n");
  config = vigil::app::parseRobotConfig(can, "robot.toml", dir);
  ASSERT_TRUE(config) << config.error().message;
  hw = vigil::app::HardwareDevices::create(*config, clock);
  ASSERT_FALSE(hw);
  EXPECT_NE(hw.error().message.find("[base] backend = \"agilex\", interface nocan7: "), std::string::npos)
      << hw.error().message;
}

TEST(HardwareDevices, SimulatedAndRealDevicesDoNotMix) {
  const auto dir = vigil::test::scratchDir("hardware_mixed");
  writeClip(dir);
  auto parse = [&](const std::string& text) {
    auto c = vigil::app::parseRobotConfig(text, "robot.toml", dir);
    EXPECT_TRUE(c) << c.error().message;
    return *c;
  };
  auto expectRefused = [](const vigil::app::RobotConfig& c, const std::string& needle) {
    auto r = vigil::app::runFirmware(c, {});
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find(needle), std::string::npos) << r.error().message;
  };
  // A real base with the scripted pad or the simulated GPIO lines.
  auto c = parse(robotFile(dir, "/dev/ttyUSB0"));
  c.joystick.backend = "scripted";
  expectRefused(c, "[joystick] backend = \"scripted\" is simulated");
  c = parse(robotFile(dir, "/dev/ttyUSB0"));
  c.gpio.backend = "sim";
  expectRefused(c, "[gpio] backend = \"sim\" is simulated");
  // The simulated camera behind a real base.
  c = parse(robotFile(dir, "/dev/ttyUSB0"));
  c.camera.backend = "sim";
  expectRefused(c, "needs a real camera");
  // Lockstep is for simulation only.
  c = parse(robotFile(dir, "/dev/ttyUSB0"));
  c.realtime = false;
  expectRefused(c, "realtime = false is for simulation only");
  // A real pad or GPIO in front of the simulated world.
  c = parse("[robot]\nroute_file = \"" + (dir / "route.vgr").string() +
            "\"\n[joystick]\nbackend = \"evdev\"\ndevice = \"/dev/input/event0\"\n");
  expectRefused(c, "[joystick] backend = \"evdev\" needs a real base");
  c = parse(robotFile(dir, "/dev/ttyUSB0"));
  c.base.backend = "sim";
  expectRefused(c, "[camera] backend = \"video\" needs a real base");
}

}  // namespace
