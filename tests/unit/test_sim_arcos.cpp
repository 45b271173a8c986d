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
#include "vigil/app/sim_arcos.hpp"
#include "vigil/app/sim_run.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/rtos/clock.hpp"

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
