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
      {base + "[base]\nbackend = \"pioneer\"\n", "'base.backend' must be sim (got 'pioneer')"},
      {base + "[camera]\nbackend = \"replay\"\nfile = \"cameras/equirect-360.toml\"\ndevice = "
              "\"/no/such/dir\"\n",
       "camera device '/no/such/dir' is not a folder of images"},
      {base + "[camera]\nfile = \"cameras/missing.toml\"\n", "cameras/missing.toml: cannot open camera file"},
      {base + "[anomaly]\nmethod = \"magic\"\n", "unknown anomaly method 'magic'"},
      {base + "[sim]\nworld = \"moon\"\n", "[sim] world 'moon': no such world file"},
      {"[robot]\nname = \"x\"\n", "[robot] is missing required key 'route_file'"},
      {"route_file = \n", "robot.toml:1:"},
      {base + "[joystick]\naxis_linear = 99\n", "[joystick]: "},
      {base + "[navigation]\nstraight_speed_mps = 5\n", "'navigation.straight_speed_mps' must be within 0.01 and 2"},
      {base + "[sim]\nroute = [[1, 2]]\n", "'sim.route' must be [[x, y], ...] with at least two points"},
      {base + "[sim]\nroute = [[1, 2], [3, \"x\"]]\n", "'sim.route' must be"},
  };
  for (const Case& c : cases) {
    const std::string e = errorOf(c.text);
    EXPECT_NE(e.find(c.expected), std::string::npos) << "got: " << e << "\nfor:\n" << c.text;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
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
