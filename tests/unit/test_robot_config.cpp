// The robot configuration file: the shipped files are valid, every error is
// one line naming file, line and key, dump reads back into the same
// configuration, and random input never crashes the parser.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "cli_runner.hpp"
#include "test_data.hpp"
#include "vigil/app/robot_config.hpp"

namespace {

using vigil::app::loadRobotConfig;
using vigil::app::parseRobotConfig;

const std::filesystem::path kConfigDir = std::filesystem::path(VIGIL_SOURCE_DIR) / "config";

const char* kMinimal = R"([robot]
route_file = "/tmp/vigil-test-route.vgr"
)";

// A v4l2 camera table, for cases that add one key (lines 3-6 after kMinimal).
const std::string kV4l2 =
    "[camera]\nbackend = \"v4l2\"\nfile = \"cameras/equirect-360.toml\"\ndevice = \"/dev/video0\"\n";

std::string errorOf(const std::string& text) {
  auto c = parseRobotConfig(text, "robot.toml", kConfigDir);
  EXPECT_FALSE(c) << text;
  return c ? std::string() : c.error().message;
}

TEST(RobotConfig, ShippedFilesAreValid) {
  for (const char* name : {"sim.toml", "sim-realtime.toml"}) {
    auto c = loadRobotConfig(kConfigDir / name);
    ASSERT_TRUE(c) << name << ": " << c.error().message;
    EXPECT_EQ(c->camera.backend, "sim");
    EXPECT_EQ(c->firmware.tasks.control_hz, 15.0);
    EXPECT_EQ(c->firmware.anomaly.method, "robust");
    EXPECT_EQ(c->firmware.route_file.filename(), "route.vgr");
    EXPECT_TRUE(c->firmware.route_file.is_absolute());
  }
  EXPECT_FALSE(loadRobotConfig(kConfigDir / "sim.toml")->realtime);
  EXPECT_TRUE(loadRobotConfig(kConfigDir / "sim-realtime.toml")->realtime);
  // The P3-AT example: checked without its devices (none exists here).
  auto p3at = loadRobotConfig(kConfigDir / "robot-p3at.toml");
  ASSERT_TRUE(p3at) << p3at.error().message;
  EXPECT_EQ(p3at->base.backend, "pioneer");
  EXPECT_EQ(p3at->camera.backend, "v4l2");
  EXPECT_EQ(p3at->joystick.backend, "evdev");
  EXPECT_EQ(p3at->gpio.backend, "gpiod");
  EXPECT_TRUE(p3at->realBase());
  EXPECT_FALSE(p3at->usesSimulation());
}

TEST(RobotConfig, DefaultsAreTheFirmwaresOwn) {
  auto c = parseRobotConfig(kMinimal, "robot.toml", kConfigDir);
  ASSERT_TRUE(c) << c.error().message;
  const vigil::app::FirmwareParams defaults;
  EXPECT_EQ(c->firmware.safety.camera_timeout_ns, defaults.safety.camera_timeout_ns);
  EXPECT_EQ(c->firmware.safety.base_timeout_ns, defaults.safety.base_timeout_ns);
  EXPECT_EQ(c->firmware.safety.control_miss_limit, defaults.safety.control_miss_limit);
  EXPECT_EQ(c->firmware.safety.confidence_floor, defaults.safety.confidence_floor);
  EXPECT_EQ(c->firmware.safety.confidence_timeout_ns, defaults.safety.confidence_timeout_ns);
  EXPECT_EQ(c->firmware.tasks.safety_hz, defaults.tasks.safety_hz);
  EXPECT_EQ(c->firmware.anomaly.method, defaults.anomaly.method);
}

TEST(RobotConfig, EachBadFileIsOneLineNamingTheKey) {
  const std::string base = kMinimal;
  struct Case {
    std::string text;
    std::string expected;
  };
  const Case cases[] = {
      {base + "[tasks]\ncontrol_hz = \"fast\"\n", "robot.toml:4:14: 'tasks.control_hz' must be a number"},
      {base + "[tasks]\ncontrol_hz = 100\n", "robot.toml:4:14: 'tasks.control_hz' must be within 1 and 30"},
      {base + "[tasks]\nsafety_hz = 5\n", "'tasks.safety_hz' must be within 10 and 1000"},
      {base + "[tasks]\ncontrl_hz = 15\n", "robot.toml:4:1: unknown key 'tasks.contrl_hz'"},
      {base + "[cameras]\n", "unknown key 'cameras'"},
      {base + "[safety]\ndeadman_fault = 1\n", "'safety.deadman_fault' must be true or false"},
      {base + "[safety]\ncontrol_miss_limit = 0\n", "'safety.control_miss_limit' must be an integer >= 1"},
      {base + "[base]\nbackend = \"serial\"\n", "robot.toml:4:11: 'base.backend' must be"},
      {base + "[base]\nbackend = \"pioneer\"\n", "[base] backend = \"pioneer\" needs device"},
      {base + "[base]\nbaud = 14400\n",
       "robot.toml:4:8: [base] baud must be 9600, 19200, 38400, 57600 or 115200"},
      {base + "[base]\nbaud = 4800\n", "robot.toml:4:8: 'base.baud' must be an integer >= 9600"},
      {base + "[base]\nlink_timeout_ms = 5\n", "'base.link_timeout_ms' must be within 50 and 10000"},
      {base + "[base]\ncommand_rate_hz = 0\n", "'base.command_rate_hz' must be within 1 and 100"},
      {base + "[base]\nuse_vel2 = \"yes\"\n", "'base.use_vel2' must be true or false"},
      {base + "[base]\nparity = \"odd\"\n", "robot.toml:4:1: unknown key 'base.parity'"},
      {base + "[tasks]\nio_hz = 10\n[base]\nbackend = \"sim-arcos\"\n", "needs [tasks] io_hz >= 20"},
      {base + "[camera]\nbackend = \"replay\"\nfile = \"cameras/equirect-360.toml\"\ndevice = "
              "\"/no/such/dir\"\n",
       "camera device '/no/such/dir' is not a folder of images"},
      {base + "[camera]\nfile = \"cameras/missing.toml\"\n", "cameras/missing.toml: cannot open camera file"},
      {base + "[anomaly]\nmethod = \"magic\"\n", "unknown anomaly method 'magic'"},
      {base + "[sim]\nworld = \"moon\"\n", "[sim] world 'moon': no such world file"},
      {"[robot]\nname = \"x\"\n", "[robot] is missing required key 'route_file'"},
      {"route_file = \n", "robot.toml:1:"},
      {base + "[joystick]\naxis_linear = 99\n", "[joystick]: "},
      {base + "[navigation]\nstraight_speed_mps = 5\n",
       "'navigation.straight_speed_mps' must be within 0.01 and 2"},
      {base + "[sim]\nroute = [[1, 2]]\n", "'sim.route' must be [[x, y], ...] with at least two points"},
      {base + "[sim]\nroute = [[1, 2], [3, \"x\"]]\n", "'sim.route' must be"},
      // [base] backend = "agilex": the CAN keys, not the ARCOS ones.
      {base + "[base]\nbackend = \"agilex\"\ndevice = \"/dev/ttyUSB0\"\n",
       "robot.toml:5:10: 'base.device' applies to backend \"sim\", \"sim-arcos\" or \"pioneer\" only "
       "(backend "
       "is \"agilex\")"},
      {base + "[base]\ninterface = \"can0\"\n",
       "robot.toml:4:13: 'base.interface' applies to backend \"agilex\" only (backend is \"sim\")"},
      {base + "[base]\nbackend = \"agilex\"\ntrack_width_m = 0\n",
       "robot.toml:5:17: 'base.track_width_m' must be within 0.05 and 5"},
      {base + "[base]\nbackend = \"agilex\"\ncommand_period_ms = 500\n",
       "'base.command_period_ms' must be within 10 and 100"},
      {base + "[base]\nbackend = \"agilex\"\ninterface = \"a-very-long-can-name\"\n",
       "robot.toml:5:13: agilex: interface 'a-very-long-can-name' must be 1..15 characters"},
      {base + "[tasks]\nio_hz = 20\n[base]\nbackend = \"agilex\"\n",
       "robot.toml:6:11: [base] backend = \"agilex\" needs [tasks] io_hz >= 50.0"},
      // [joystick] backend = "evdev".
      {base + "[joystick]\nbackend = \"evdev\"\n",
       "robot.toml:4:11: [joystick] backend = \"evdev\" needs device (/dev/input/eventN) or name"},
      {base + "[joystick]\nname = \"Xbox\"\n",
       "robot.toml:4:8: 'joystick.name' applies to backend \"evdev\" only (backend is \"scripted\")"},
      {base + "[joystick]\nbackend = \"hid\"\n", "'joystick.backend' must be scripted | evdev | none"},
      // [gpio] backend = "gpiod": every role, its keys.
      {base + "[gpio]\nbackend = \"gpiod\"\n",
       "robot.toml:4:11: [gpio] backend = \"gpiod\" needs [gpio.teach] (chip, line; line = -1 if it is not "
       "wired)"},
      {base + "[gpio]\nbackend = \"gpiod\"\n[gpio.teach]\nchip = \"gpiochip0\"\nline = 17\n",
       "needs [gpio.patrol]"},
      {base + "[gpio]\nbackend = \"gpiod\"\n[gpio.teach]\nchip = \"gpiochip0\"\nline = 17\npull = 1\n",
       "robot.toml:8:1: unknown key 'gpio.teach.pull'"},
      {base + "[gpio]\nbackend = \"gpiod\"\n[gpio.teach]\nchip = \"gpiochip0\"\nline = -2\n",
       "robot.toml:7:8: 'gpio.teach.line' must be an integer >= -1 (got -2)"},
      {base + "[gpio]\nbackend = \"gpiod\"\n[gpio.teach]\nline = 3\n",
       "[gpio.teach] is missing required key 'chip' (the line is wired)"},
      {base + "[gpio]\nbackend = \"gpiod\"\n[gpio.teach]\nchip = \"gpiochip0\"\nline = 3\nbias = \"up\"\n",
       "robot.toml:8:8: 'gpio.teach.bias' must be as-is | pull-up | pull-down | disabled (got 'up')"},
      {base + "[gpio]\ndebounce_ms = 5\n", "'gpio.debounce_ms' applies to backend \"gpiod\" only"},
      {base + "[gpio.teach]\nline = 3\n",
       "'gpio.teach' applies to backend \"gpiod\" only (backend is \"sim\")"},
      // The capture backends' keys ([camera] backend = "v4l2" | "video").
      {base + "[camera]\nbackend = \"usb\"\n",
       "'camera.backend' must be sim | replay | v4l2 | video (got 'usb')"},
      {base + kV4l2 + "fourcc = \"H264\"\n",
       "robot.toml:7:10: 'camera.fourcc' must be MJPG | YUYV (got 'H264')"},
      {base + kV4l2 + "width = 640\n",
       "robot.toml:7:9: camera width 640 differs from the camera file's image_width 1024"},
      {base + kV4l2 + "height = 480\n", "camera height 480 differs from the camera file's image_height 512"},
      {base + kV4l2 + "width = 8\n", "'camera.width' must be an integer >= 16 (got 8)"},
      {base + kV4l2 + "width = 100000\n", "'camera.width' must be at most 8192"},
      {base + kV4l2 + "fps = 0\n", "'camera.fps' must be within 1 and 240"},
      {base + kV4l2 + "stall_timeout_ms = 1\n", "'camera.stall_timeout_ms' must be within 10 and 60000"},
      {base + kV4l2 + "reconnect_ms = 0\n", "'camera.reconnect_ms' must be within 10 and 60000"},
      {base + kV4l2 + "fps = 5\nstall_timeout_ms = 300\n",
       "robot.toml:8:20: camera stall_timeout_ms 300.0 is shorter than two frame periods at 5.0 fps"},
      {base + kV4l2 + "loop = true\n", "robot.toml:7:8: 'camera.loop' applies to backend \"video\" only"},
      {base + kV4l2 + "fpss = 30\n", "unknown key 'camera.fpss'"},
      {base + "[camera]\nbackend = \"v4l2\"\nfile = \"cameras/equirect-360.toml\"\n",
       "robot.toml:4:11: the v4l2 camera needs [camera] device"},
      {base + "[camera]\nbackend = \"v4l2\"\ndevice = \"/dev/video0\"\n",
       "the v4l2 camera needs [camera] file"},
      {base + "[camera]\nfourcc = \"MJPG\"\n",
       "'camera.fourcc' applies to backend \"v4l2\" only (backend is \"sim\")"},
      {base + "[camera]\nstall_timeout_ms = 100\n",
       "'camera.stall_timeout_ms' applies to backend \"v4l2\" or \"video\" only"},
      {base + "[camera]\nbackend = \"video\"\nfile = \"cameras/equirect-360.toml\"\n",
       "the video camera needs [camera] video"},
      {base +
           "[camera]\nbackend = \"video\"\nfile = \"cameras/equirect-360.toml\"\nvideo = \"/no/such.avi\"\n",
       "robot.toml:6:9: camera video '/no/such.avi': no such file or folder"},
      {base + "[camera]\nbackend = \"video\"\nfile = \"cameras/equirect-360.toml\"\nvideo = \"cameras\"\n",
       "is a folder of images: give [camera] rate (fps) > 0"},
      {base + "[camera]\nbackend = \"video\"\nfile = \"cameras/equirect-360.toml\"\nvideo = \"cameras\"\n"
              "rate = 5\ndevice = \"/dev/video0\"\n",
       "'camera.device' applies to backend \"sim\", \"replay\" or \"v4l2\" only"},
      {base + "[camera]\nbackend = \"video\"\nfile = \"cameras/equirect-360.toml\"\nvideo = \"cameras\"\n"
              "rate = -1\n",
       "'camera.rate' must be within 0 and 1000"},
  };
  for (const Case& c : cases) {
    const std::string e = errorOf(c.text);
    EXPECT_NE(e.find(c.expected), std::string::npos) << "got: " << e << "\nfor:\n" << c.text;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
}

TEST(RobotConfig, PioneerAndSimArcosBases) {
  const std::string text = std::string(kMinimal) +
                           "[base]\nbackend = \"pioneer\"\ndevice = \"/dev/ttyUSB0\"\nbaud = 115200\n"
                           "command_rate_hz = 10\nlink_timeout_ms = 800\nuse_vel2 = true\n";
  auto c = parseRobotConfig(text, "robot.toml", kConfigDir);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->base.backend, "pioneer");
  EXPECT_TRUE(c->baseOverArcos());
  EXPECT_EQ(c->pioneer.device, "/dev/ttyUSB0");
  EXPECT_EQ(c->pioneer.baud, 115200);
  EXPECT_EQ(c->pioneer.command_rate_hz, 10.0);
  EXPECT_EQ(c->pioneer.link_timeout_ns, 800'000'000);
  EXPECT_TRUE(c->pioneer.use_vel2);
  // The dump keeps every key and reads back the same.
  const std::string dumped = vigil::app::formatRobotConfig(*c);
  auto back = parseRobotConfig(dumped, "dump.toml", "/");
  ASSERT_TRUE(back) << back.error().message << "\n" << dumped;
  EXPECT_EQ(back->pioneer.baud, 115200);
  EXPECT_EQ(back->pioneer.link_timeout_ns, 800'000'000);
  EXPECT_TRUE(back->pioneer.use_vel2);
  EXPECT_EQ(back->base.device, "/dev/ttyUSB0");
  // The simulated world behind the ARCOS simulator is a simulation.
  auto arcos =
      parseRobotConfig(std::string(kMinimal) + "[base]\nbackend = \"sim-arcos\"\n", "robot.toml", kConfigDir);
  ASSERT_TRUE(arcos) << arcos.error().message;
  EXPECT_TRUE(arcos->usesSimulation());
  EXPECT_TRUE(arcos->baseOverArcos());
  EXPECT_EQ(arcos->pioneer.baud, 38400);  // the P3-AT's rate by default
}

// The six GPIO roles on gpiochip0, the siren on `siren_line`.
std::string gpiodTables(int siren_line, const std::string& output_extra = "") {
  std::string t = "[gpio]\nbackend = \"gpiod\"\ndebounce_ms = 20\n";
  const char* buttons[] = {"teach", "patrol", "reset"};
  for (int i = 0; i < 3; ++i)
    t += "[gpio." + std::string(buttons[i]) + "]\nchip = \"gpiochip0\"\nline = " + std::to_string(17 + i) +
         "\nactive_low = true\nbias = \"pull-up\"\n";
  t += "[gpio.alarm_lamp]\nchip = \"gpiochip0\"\nline = 23\n" + output_extra;
  t += "[gpio.fault_lamp]\nline = -1\n";
  t += "[gpio.siren]\nchip = \"gpiochip0\"\nline = " + std::to_string(siren_line) + "\n";
  return t;
}

TEST(RobotConfig, HardwareBackendsReadAndDumpBack) {
  const std::string text = std::string(kMinimal) + kV4l2 +
                           "[tasks]\nio_hz = 100\n"
                           "[base]\nbackend = \"agilex\"\ninterface = \"can1\"\ntrack_width_m = 0.49\n"
                           "max_linear_mps = 1.0\ncommand_period_ms = 10\nlink_timeout_ms = 300\n"
                           "enable_timeout_ms = 3000\n"
                           "[joystick]\nbackend = \"evdev\"\nname = \"Xbox Wireless\"\nrequired = true\n"
                           "enable_button = 4\n" +
                           gpiodTables(24);
  auto c = parseRobotConfig(text, "robot.toml", kConfigDir);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_TRUE(c->realBase());
  EXPECT_FALSE(c->usesSimulation());
  EXPECT_EQ(c->agilex.interface, "can1");
  EXPECT_EQ(c->agilex.track_width_m, 0.49);
  EXPECT_EQ(c->agilex.max_linear_mps, 1.0);
  EXPECT_EQ(c->agilex.command_period_ns, 10'000'000);
  EXPECT_EQ(c->agilex.link_timeout_ns, 300'000'000);
  EXPECT_EQ(c->agilex.enable_timeout_ns, 3'000'000'000);
  EXPECT_EQ(c->agilex.command_timeout_ns, 500'000'000);  // the driver's default
  EXPECT_EQ(c->evdev.name, "Xbox Wireless");
  EXPECT_EQ(c->evdev.path, "");
  EXPECT_TRUE(c->evdev.required);
  EXPECT_EQ(c->firmware.teleop.enable_button, 4);
  const auto& g = c->gpiod;
  EXPECT_EQ(g.debounce_ns, 20'000'000);
  EXPECT_EQ(g.buttons[1].chip, "gpiochip0");
  EXPECT_EQ(g.buttons[1].offset, 18);
  EXPECT_TRUE(g.buttons[1].active_low);
  EXPECT_EQ(g.buttons[1].bias, vigil::drivers::hw::GpioBias::kPullUp);
  EXPECT_EQ(g.outputs[0].offset, 23);
  EXPECT_FALSE(g.outputs[0].active_low);
  EXPECT_FALSE(g.outputs[1].wired());
  EXPECT_EQ(g.outputs[2].chip, "gpiochip0");
  EXPECT_EQ(g.outputs[2].offset, 24);

  const std::string dumped = vigil::app::formatRobotConfig(*c);
  EXPECT_EQ(dumped.find("baud"), std::string::npos) << "an ARCOS key in an agilex dump:\n" << dumped;
  auto back = parseRobotConfig(dumped, "dump.toml", "/");
  ASSERT_TRUE(back) << back.error().message << "\n" << dumped;
  const std::string again = vigil::app::formatRobotConfig(*back);
  EXPECT_EQ(again.substr(again.find('\n')), dumped.substr(dumped.find('\n')));
  EXPECT_EQ(back->agilex.link_timeout_ns, 300'000'000);
  EXPECT_EQ(back->gpiod.buttons[2].offset, 19);
  EXPECT_EQ(back->gpiod.buttons[2].bias, vigil::drivers::hw::GpioBias::kPullUp);
  EXPECT_EQ(back->evdev.name, "Xbox Wireless");

  // The driver's own checks, at the key: two roles on one line; a bias on an output.
  EXPECT_NE(errorOf(std::string(kMinimal) + gpiodTables(23)).find("robot.toml:4:11: [gpio]: gpiod"),
            std::string::npos)
      << errorOf(std::string(kMinimal) + gpiodTables(23));
  EXPECT_NE(errorOf(std::string(kMinimal) + gpiodTables(24, "bias = \"pull-up\"\n"))
                .find("'gpio.alarm_lamp.bias' applies to the buttons only"),
            std::string::npos);
  // evdev by path.
  auto pad = parseRobotConfig(std::string(kMinimal) +
                                  "[joystick]\nbackend = \"evdev\"\ndevice = "
                                  "\"/dev/input/event3\"\n",
                              "robot.toml", kConfigDir);
  ASSERT_TRUE(pad) << pad.error().message;
  EXPECT_EQ(pad->evdev.path, "/dev/input/event3");
  EXPECT_FALSE(pad->evdev.required);
}

TEST(RobotConfig, DumpReadsBackIntoTheSameConfiguration) {
  auto c = loadRobotConfig(kConfigDir / "sim.toml");
  ASSERT_TRUE(c) << c.error().message;
  const std::string dumped = vigil::app::formatRobotConfig(*c);
  auto back = parseRobotConfig(dumped, "dump.toml", "/");
  ASSERT_TRUE(back) << back.error().message << "\n" << dumped;
  // The same, but for the first line (it names the file it came from).
  const std::string again = vigil::app::formatRobotConfig(*back);
  EXPECT_EQ(again.substr(again.find('\n')), dumped.substr(dumped.find('\n')));
}

TEST(RobotConfig, CaptureCameraKeysReadAndDumpBack) {
  auto dumpsBack = [](const vigil::app::RobotConfig& c) {
    const std::string dumped = vigil::app::formatRobotConfig(c);
    auto back = parseRobotConfig(dumped, "dump.toml", "/");
    ASSERT_TRUE(back) << back.error().message << "\n" << dumped;
    const std::string again = vigil::app::formatRobotConfig(*back);
    EXPECT_EQ(again.substr(again.find('\n')), dumped.substr(dumped.find('\n')));
  };
  // v4l2: the size defaults to the camera file's (equirect-360: 1024 x 512).
  auto c = parseRobotConfig(std::string(kMinimal) + kV4l2 +
                                "fourcc = \"YUYV\"\nfps = 15\nstall_timeout_ms = 300\nreconnect_ms = 250\n",
                            "robot.toml", kConfigDir);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->camera.backend, "v4l2");
  EXPECT_EQ(c->camera.device, "/dev/video0");
  EXPECT_EQ(c->camera_capture.fourcc, "YUYV");
  EXPECT_EQ(c->camera_capture.width, 1024);
  EXPECT_EQ(c->camera_capture.height, 512);
  EXPECT_EQ(c->camera_capture.fps, 15.0);
  EXPECT_EQ(c->camera_capture.stall_timeout_ms, 300.0);
  EXPECT_EQ(c->camera_capture.reconnect_ms, 250.0);
  dumpsBack(*c);
  // Width and height given: equal to the camera file's, accepted.
  c = parseRobotConfig(std::string(kMinimal) + kV4l2 + "width = 1024\nheight = 512\n", "robot.toml",
                       kConfigDir);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->camera_capture.fourcc, "MJPG");
  EXPECT_EQ(c->camera_capture.fps, 30.0);
  EXPECT_EQ(c->camera_capture.stall_timeout_ms, 200.0);

  // video: a path relative to the file's folder, rate and loop.
  const auto dir = vigil::test::scratchDir("robot_config_video");
  std::ofstream(dir / "clip.avi") << "x";
  std::filesystem::copy_file(kConfigDir / "cameras/equirect-360.toml", dir / "cam.toml");
  c = parseRobotConfig(std::string(kMinimal) +
                           "[camera]\nbackend = \"video\"\nfile = \"cam.toml\"\nvideo = \"clip.avi\"\n"
                           "rate = 12.5\nloop = true\n",
                       "robot.toml", dir);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->camera_capture.video, dir / "clip.avi");
  EXPECT_EQ(c->camera_capture.rate, 12.5);
  EXPECT_TRUE(c->camera_capture.loop);
  EXPECT_EQ(c->camera_capture.stall_timeout_ms, 200.0);
  dumpsBack(*c);
  const std::string dumped = vigil::app::formatRobotConfig(*c);
  EXPECT_EQ(dumped.find("fourcc"), std::string::npos) << "a v4l2 key in a video camera's dump:\n" << dumped;
}

// Fuzz-style: mutations of a valid file (bytes flipped, dropped, duplicated,
// random printable runs inserted) never crash; each result is a
// configuration or one error line.
TEST(RobotConfig, RandomInputNeverCrashes) {
  const auto text = vigil::test::slurp(kConfigDir / "sim.toml");
  ASSERT_FALSE(text.empty());
  std::mt19937 rng(1234);
  const int iterations = vigil::test::kOptimisedBuild ? 3000 : 600;
  int accepted = 0;
  for (int i = 0; i < iterations; ++i) {
    std::string s = text;
    const int edits = 1 + static_cast<int>(rng() % 6);
    for (int e = 0; e < edits && !s.empty(); ++e) {
      const std::size_t at = rng() % s.size();
      switch (rng() % 4) {
        case 0:
          s[at] = static_cast<char>(rng() % 256);
          break;
        case 1:
          s.erase(at, 1 + rng() % 8);
          break;
        case 2:
          s.insert(at, s.substr(rng() % s.size(), 1 + rng() % 16));
          break;
        default:
          for (int k = 0; k < 4; ++k)
            s.insert(s.begin() + static_cast<std::ptrdiff_t>(at), static_cast<char>(32 + rng() % 95));
      }
    }
    auto c = parseRobotConfig(s, "fuzz.toml", kConfigDir);
    if (c)
      ++accepted;
    else
      EXPECT_EQ(c.error().message.find('\n'), std::string::npos) << c.error().message;
  }
  EXPECT_LT(accepted, iterations);
}

TEST(RobotConfig, CommandLineCheckAndDump) {
  const auto dir = vigil::test::scratchDir("robot_config_cli");
  const std::string sim = "'" + (kConfigDir / "sim.toml").string() + "'";
  const auto ok = vigil::test::runVigil("config check " + sim, dir);
  EXPECT_EQ(ok.rc, 0) << ok.err;
  EXPECT_NE(ok.out.find("OK"), std::string::npos);
  const auto dump = vigil::test::runVigil("config dump " + sim, dir);
  EXPECT_EQ(dump.rc, 0) << dump.err;
  EXPECT_NE(dump.out.find("control_hz = 15.0"), std::string::npos) << dump.out;
  vigil::test::expectBadInput(vigil::test::runVigil("config check /no/such/robot.toml", dir),
                              "/no/such/robot.toml: cannot open robot configuration");
  std::ofstream(dir / "bad.toml") << kMinimal << "[tasks]\ncontrol_hz = 100\n";
  vigil::test::expectBadInput(
      vigil::test::runVigil("config check '" + (dir / "bad.toml").string() + "'", dir),
      "bad.toml:4:14: 'tasks.control_hz' must be within 1 and 30");
}

}  // namespace
