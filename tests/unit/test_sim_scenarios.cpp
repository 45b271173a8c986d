// Closed-loop scenarios: teach then patrol in each shipped world through the
// real firmware tasks, against the acceptance figures. A smaller
// version of `make sim-eval` (which runs seeds 1-10 of every case).
//
// Release build only: a patrol is ~30 s of computation optimised and many
// minutes under AddressSanitizer in a Debug build.
#include <gtest/gtest.h>

#include <filesystem>
#include <iostream>
#include <string>

#include "test_data.hpp"
#include "vigil/app/sim_run.hpp"

namespace {

using vigil::app::SimOptions;
using vigil::app::SimSummary;

using vigil::test::kOptimisedBuild;

SimSummary run(SimOptions opt, const std::string& label) {
  opt.out_dir = vigil::test::scratchDir("sim_" + label);
  auto result = vigil::app::runSimulation(opt);
  EXPECT_TRUE(result) << (result ? "" : result.error().message);
  if (!result) return {};
  std::cout << label << ": " << result->metrics["route_following"].dump() << " realtime x"
            << result->realtime_factor << "\n";
  return *result;
}

SimOptions world(const std::string& name, std::uint64_t seed) {
  SimOptions opt;
  opt.world_file = std::filesystem::path(VIGIL_SOURCE_DIR) / "config/worlds" / (name + ".toml");
  opt.seed = seed;
  // The worst start the issue allows: 0.3 m off the route and 10 deg turned.
  opt.lateral_offset_m = (seed % 2 == 0) ? 0.3 : -0.3;
  opt.heading_offset_deg = (seed % 2 == 0) ? -10.0 : 10.0;
  opt.anomaly_method.clear();  // route following only; test_sim_anomaly covers the anomaly task
  return opt;
}

void expectFollowsTheRoute(const SimSummary& s, double convergence_limit_m, double along_rms_limit_m) {
  EXPECT_TRUE(s.completed);
  ASSERT_TRUE(s.convergence_m.has_value()) << "never converged";
  EXPECT_LE(*s.convergence_m, convergence_limit_m);
  EXPECT_LE(s.lateral_rms_m, 0.03);
  EXPECT_LE(s.lateral_max_m, 0.10);
  EXPECT_LE(s.along_route_rms_m, along_rms_limit_m);
  EXPECT_LE(s.heading_rms_deg, 2.0);
  EXPECT_EQ(s.metrics["route_following"]["safe_stops"].get<int>(), 0);
}

class SimScenario : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!kOptimisedBuild) GTEST_SKIP() << "closed-loop scenarios run in the release tree (make test-release)";
  }
};

TEST_F(SimScenario, CorridorFromTheWorstStart) {
  expectFollowsTheRoute(run(world("corridor", 4), "corridor"), 6.0, 0.05);
}

TEST_F(SimScenario, LabFromTheWorstStart) {
  expectFollowsTheRoute(run(world("lab", 5), "lab"), 10.0, 0.05);
}

TEST_F(SimScenario, OfficeFromTheWorstStart) {
  expectFollowsTheRoute(run(world("office", 6), "office"), 10.0, 0.05);
}

// The paper's experiments stored a reference every 7 cm; and the wheels
// read 3 % long since teaching.
TEST_F(SimScenario, OfficeSevenCentimetreReferencesAndOdometryScaleError) {
  SimOptions opt = world("office", 7);
  opt.reference_policy = vigil::dsp::ReferencePolicy::kFixedSpacing;
  opt.patrol_odometry_scale = 1.03;
  expectFollowsTheRoute(run(opt, "office_7cm_scale"), 10.0, 0.05);
}

// Paper §6: lighting does not affect path following (patch normalisation).
TEST_F(SimScenario, LabUnderDimLighting) {
  SimOptions opt = world("lab", 8);
  opt.light_gain = 0.6;
  opt.auto_gain = false;  // fixed exposure: the images really are 40 % darker
  const SimSummary s = run(opt, "lab_dim");
  EXPECT_TRUE(s.completed);
  EXPECT_LE(s.lateral_rms_m, 0.03);
}

}  // namespace
