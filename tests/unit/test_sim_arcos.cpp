// The whole simulated patrol over the real serial protocol: world ->
// ARCOS controller simulator -> pty -> PioneerBase -> firmware -> mission,
// against the same seed over the direct sim backend (issue 6: route-following
// figures within 20 %). A short route so that both runs take well under a
// minute in the release tree.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>

#include "test_data.hpp"
#include "vigil/app/firmware.hpp"
#include "vigil/app/sim_arcos.hpp"
#include "vigil/app/sim_run.hpp"
#include "vigil/drivers/sim/scripted_gamepad.hpp"
#include "vigil/drivers/sim/sim_camera.hpp"
#include "vigil/drivers/sim/sim_gpio.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/rtos/clock.hpp"
#include "vigil/rtos/lockstep_scheduler.hpp"

#include <opencv2/core.hpp>

namespace {

using vigil::app::SimOptions;
using vigil::app::SimSummary;

// The corridor with a shorter route (10 m, its first corner).
std::filesystem::path shortCorridor() {
  const std::filesystem::path src = std::filesystem::path(VIGIL_SOURCE_DIR) / "config/worlds/corridor.toml";
  std::ifstream in(src);
  std::stringstream text;
  text << in.rdbuf();
  std::string world = text.str();
  const std::size_t from = world.find("waypoints = [");
  EXPECT_NE(from, std::string::npos) << "the corridor's route was not found";
  if (from == std::string::npos) return src;
  std::size_t to = from + 12;  // at the opening bracket
  for (int depth = 0; to < world.size(); ++to) {
    if (world[to] == '[') ++depth;
    if (world[to] == ']' && --depth == 0) break;
  }
  world.replace(from, to + 1 - from, "waypoints = [[8.0, 1.0], [15.0, 1.0], [15.0, 4.0]]");
  const std::filesystem::path dir = vigil::test::scratchDir("sim_arcos_world");
  const std::filesystem::path out = dir / "corridor-short.toml";
  std::ofstream(out) << world;
  // The world's textures are found relative to the file.
  std::error_code ec;
  std::filesystem::remove(dir / "textures", ec);
  std::filesystem::create_directory_symlink(src.parent_path() / "textures", dir / "textures", ec);
  return out;
}

SimSummary run(const std::string& base_link, const std::filesystem::path& world) {
  SimOptions opt;
  opt.world_file = world;
  opt.seed = 3;
  opt.lateral_offset_m = 0.2;
  opt.heading_offset_deg = -5.0;
  opt.anomaly_method.clear();
  opt.write_files = false;
  opt.base_link = base_link;
  opt.out_dir = vigil::test::scratchDir("sim_arcos_" + base_link);
  auto r = vigil::app::runSimulation(opt);
  EXPECT_TRUE(r) << (r ? "" : r.error().message);
  if (!r) return {};
  std::cout << base_link << ": " << r->metrics["route_following"].dump() << "\n";
  if (r->metrics.contains("arcos")) std::cout << "  arcos: " << r->metrics["arcos"].dump() << "\n";
  return *r;
}

void expectWithin20Percent(double arcos, double direct, const char* what) {
  EXPECT_LE(std::abs(arcos - direct), 0.2 * std::abs(direct))
      << what << ": arcos " << arcos << ", direct " << direct;
}

}  // namespace

// The link alone (every build): the world's base driven through the
// driver, the pty and the simulator; the robot swapped under the controller
// (carried) without an odometry jump.
TEST(SimArcos, WorldBaseBehindTheControllerSimulator) {
  vigil::rtos::ManualClock clock(0);
  auto params = vigil::drivers::sim::SimSkidSteerParams::ideal();
  vigil::drivers::sim::SimSkidSteerBase robot(params, clock);
  ASSERT_TRUE(robot.configure());
  ASSERT_TRUE(robot.activate());
  auto link = vigil::app::SimArcosLink::create(robot, clock, {});
  ASSERT_TRUE(link) << link.error().message;
  vigil::drivers::BaseDriver& base = (*link)->base();
  auto run = [&](vigil::drivers::sim::SimSkidSteerBase& r, double v, double w, int steps) {
    for (int i = 0; i < steps; ++i) {  // 10 ms world steps, io every 50 ms, control every ~66 ms
      clock.advance(10'000'000);
      const std::int64_t now = clock.now();
      r.step(0.01);
      (*link)->step(now);
      if (i % 7 == 0) base.send({now, v, w});
      if (i % 5 == 0) base.service(now);
    }
  };
  run(robot, 0.3, 0.0, 400);  // 4 s
  run(robot, 0.0, 0.0, 200);
  vigil::drivers::BaseOdometry o;
  ASSERT_TRUE(base.latestOdometry(o));
  EXPECT_GT(o.x_m, 0.5);
  EXPECT_NEAR(o.x_m, robot.truePose().x_m, 0.005);  // ideal base: odometry = truth, to a millimetre
  EXPECT_NEAR(o.heading_rad, 0.0, 0.002);
  EXPECT_TRUE(o.motors_enabled);
  // Carried: a new robot elsewhere; the controller's counters carry on.
  auto moved = params;
  moved.start_pose = {5.0, 5.0, 1.0};
  vigil::drivers::sim::SimSkidSteerBase other(moved, clock);
  ASSERT_TRUE(other.configure());
  ASSERT_TRUE(other.activate());
  (*link)->setRobot(other);
  run(other, 0.0, 0.0, 50);
  vigil::drivers::BaseOdometry still;
  ASSERT_TRUE(base.latestOdometry(still));
  EXPECT_NEAR(still.x_m, o.x_m, 0.002);
  run(other, 0.2, 0.0, 300);
  ASSERT_TRUE(base.latestOdometry(still));
  EXPECT_GT(still.x_m, o.x_m + 0.3);
  EXPECT_GT(other.trueDistanceM(), 0.3);
  EXPECT_EQ(base.health().count(vigil::drivers::BaseFailure::kProtocolError), 0U);
  EXPECT_EQ(base.health().count(vigil::drivers::BaseFailure::kLinkTimeout), 0U);
}

// The firmware teaching over the serial link when the link goes silent: the
// driver reports the link lost within its timeout, the safety task sees the
// odometry go stale and stops the mission (SAFE_STOP, "base link silent"),
// the controller's watchdog stops the robot (it cannot hear the stop), and
// the driver reconnects when the controller talks again.
TEST(SimArcos, SilentLinkStopsTheRobotAndTheDriverRecovers) {
  using vigil::app::MissionInput;
  using vigil::app::MissionState;
  using vigil::rtos::kNsPerMs;
  using vigil::rtos::TimeNs;
  vigil::rtos::ManualClock clock(0);
  vigil::drivers::sim::SimSkidSteerBase robot(vigil::drivers::sim::SimSkidSteerParams::ideal(), clock);
  ASSERT_TRUE(robot.configure());
  ASSERT_TRUE(robot.activate());
  auto link = vigil::app::SimArcosLink::create(robot, clock, {});
  ASSERT_TRUE(link) << link.error().message;
  vigil::drivers::hw::PioneerBase& base = (*link)->base();
  vigil::drivers::sim::ScriptedGamepad pad({{0.0, 0.0, 0.0}, {20.0, 0.0, 0.0}},
                                           vigil::drivers::TeleopMapping{}, {});
  ASSERT_TRUE(pad.configure());
  ASSERT_TRUE(pad.activate());
  cv::Mat texture(480, 640, CV_8UC3);
  cv::randu(texture, 0, 255);
  vigil::drivers::sim::SimCamera camera([&](TimeNs, cv::Mat& image) { texture.copyTo(image); }, clock,
                                        "test camera");
  vigil::drivers::sim::SimGpioOutputs outputs;
  vigil::app::FirmwareParams params;
  params.camera = vigil::app::simulatedCamera();
  const auto dir = vigil::test::scratchDir("sim_arcos_silent");
  params.route_file = dir / "route.vgr";
  params.anomaly.enabled = false;
  auto created = vigil::app::Firmware::create(params, {&camera, &base, &pad, &outputs});
  ASSERT_TRUE(created) << created.error().message;
  vigil::app::Firmware& fw = **created;
  vigil::rtos::LockstepScheduler scheduler(clock);
  scheduler.add({"world", 100, 10 * kNsPerMs, 0}, [&](TimeNs now) {
    robot.step(0.01);
    (*link)->step(now);
    pad.update(robot.truePose(), now);
  });
  scheduler.add({"control", 90, 66'666'667, 0}, [&](TimeNs now) {
    fw.control(now);
    fw.controlFinished(now, clock.now());
  });
  scheduler.add({"safety", 80, 20 * kNsPerMs, 0}, [&](TimeNs now) { fw.safety(now); });
  scheduler.add({"io", 50, 50 * kNsPerMs, 0}, [&](TimeNs now) { fw.io(now); });
  auto runFor = [&](TimeNs dt) { scheduler.runUntil(clock.now() + dt); };

  runFor(500 * kNsPerMs);
  fw.press(MissionInput::kTeachButton, clock.now());
  ASSERT_EQ(fw.state(), MissionState::kTeach);
  runFor(4000 * kNsPerMs);
  ASSERT_GT(robot.trueLinearMps(), 0.1) << "the scripted operator drives, over the serial link";

  const TimeNs silent_from = clock.now();
  (*link)->simulator().goSilent(silent_from, 4000 * kNsPerMs);
  std::optional<TimeNs> safe_stop, link_lost;
  while (clock.now() < silent_from + 1000 * kNsPerMs) {
    runFor(10 * kNsPerMs);
    if (!safe_stop && fw.state() == MissionState::kSafeStop) safe_stop = clock.now();
    if (!link_lost && base.health().count(vigil::drivers::BaseFailure::kLinkTimeout) > 0)
      link_lost = clock.now();
  }
  ASSERT_TRUE(safe_stop.has_value());
  ASSERT_TRUE(link_lost.has_value());
  std::cout << "silent link: SAFE_STOP after " << (*safe_stop - silent_from) / kNsPerMs
            << " ms, link timeout after " << (*link_lost - silent_from) / kNsPerMs << " ms\n";
  EXPECT_LE(*safe_stop - silent_from, 500 * kNsPerMs);  // base_timeout 300 ms + the last SIP's age + a period
  EXPECT_NE(fw.transitions().back().detail.view().find("base link silent"), std::string::npos)
      << fw.transitions().back().detail.view();
  EXPECT_LE(*link_lost - silent_from, 650 * kNsPerMs);  // link_timeout 500 ms + the last SIP's age + a period
  EXPECT_EQ(base.health().level, vigil::drivers::HealthLevel::kFailed);
  // The controller hears nothing: its 2 s watchdog stops the robot.
  runFor(2500 * kNsPerMs);
  EXPECT_EQ(robot.trueLinearMps(), 0.0);
  EXPECT_EQ((*link)->simulator().counts().watchdog_stops, 1U);
  // The controller talks again: the driver reconnects, the odometry is fresh.
  runFor(3000 * kNsPerMs);
  EXPECT_TRUE(base.linked());
  EXPECT_EQ(base.health().level, vigil::drivers::HealthLevel::kOk);
  EXPECT_EQ(base.linkInfo().connects, 2U);
  vigil::drivers::BaseOdometry o;
  ASSERT_TRUE(base.latestOdometry(o));
  EXPECT_GT(o.stamp_ns, clock.now() - 200 * kNsPerMs);
  EXPECT_TRUE((*link)->simulator().motorsEnabled());  // ENABLE again after the reconnect
  EXPECT_EQ(robot.trueLinearMps(), 0.0);              // and SAFE_STOP keeps it still
}

TEST(SimArcos, PatrolOverTheSerialProtocolFollowsTheRouteLikeTheDirectBackend) {
  if (!vigil::test::kOptimisedBuild) GTEST_SKIP() << "closed-loop patrols run in the release tree";
  const auto world = shortCorridor();
  const SimSummary direct = run("direct", world);
  const SimSummary arcos = run("arcos", world);
  ASSERT_TRUE(direct.completed);
  ASSERT_TRUE(arcos.completed);
  ASSERT_TRUE(direct.convergence_m && arcos.convergence_m);
  expectWithin20Percent(*arcos.convergence_m, *direct.convergence_m, "convergence");
  expectWithin20Percent(arcos.lateral_rms_m, direct.lateral_rms_m, "lateral RMS");
  expectWithin20Percent(arcos.along_route_rms_m, direct.along_route_rms_m, "along-route RMS");
  expectWithin20Percent(arcos.heading_rms_deg, direct.heading_rms_deg, "heading RMS");
  const auto& a = arcos.metrics["arcos"];
  EXPECT_EQ(arcos.metrics["base_link"], "arcos");
  // The link carried the run: SIPs at 10 Hz all along, nothing lost.
  EXPECT_GT(a["sips"].get<double>(), 0.9 * 10.0 * arcos.metrics["sim_time_s"].get<double>() - 20.0);
  EXPECT_EQ(a["link_timeouts"].get<int>(), 0);
  EXPECT_EQ(a["protocol_errors"].get<int>(), 0);
  EXPECT_EQ(a["connects"].get<int>(), 1);
  EXPECT_EQ(arcos.metrics["route_following"]["safe_stops"].get<int>(), 0);
}
