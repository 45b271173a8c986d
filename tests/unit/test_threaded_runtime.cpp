// The firmware on real-time threads against the simulated world: the
// simulated operator teaches a 4 m line past the suitcase with the buttons
// and the pad, carries the robot back and patrols it; every task runs
// (control, safety, io, the anomaly task woken per frame, telemetry) and the
// run stops in order. Run under ThreadSanitizer (preset tsan) this is the
// multi-task data-race check of the firmware's hand-overs.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "test_data.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/app/runtime.hpp"

namespace {

TEST(ThreadedRuntime, TeachAndPatrolAShortLineOnThreads) {
  const auto dir = vigil::test::scratchDir("threaded_runtime");
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  // Generous device timeouts: the world renders slowly under the sanitizers
  // (this test is about the hand-overs, not timing).
  const std::string text = "[robot]\nroute_file = \"" + (dir / "route.vgr").string() + "\"\nevents_dir = \"" +
                           (dir / "events").string() +
                           "\"\n[safety]\ncamera_timeout_ms = 3000\nbase_timeout_ms = 3000\n"
                           "[sim]\nworld = \"lab\"\nanomalies = \"all\"\nroute = [[1.5, 1.2], [5.5, 1.2]]\n";
  auto config =
      vigil::app::parseRobotConfig(text, "test.toml", std::filesystem::path(VIGIL_SOURCE_DIR) / "config");
  ASSERT_TRUE(config) << config.error().message;
  ASSERT_TRUE(config->realtime);
  vigil::app::RunOptions options;
  // A limit: the operator's script ends the run long before (under
  // ThreadSanitizer the patrol with its alarms, each held 3 s, takes ~2 min).
  options.duration_s = 300.0;
  auto report = vigil::app::runFirmware(*config, options);
  ASSERT_TRUE(report) << report.error().message;
  for (const auto& n : report->notes) std::printf("note: %s\n", n.c_str());
  for (const auto& t : report->transitions) std::printf("  %s\n", t.c_str());
  std::printf("%s", vigil::app::formatRunStats(*report).c_str());
  EXPECT_TRUE(report->realtime);
  EXPECT_EQ(report->operator_phase, "done");
  EXPECT_TRUE(report->route_completed);
  EXPECT_EQ(report->final_state, vigil::app::MissionState::kIdle);
  for (const auto& t : report->tasks) {
    EXPECT_GT(t.stats.releases, 0u) << t.name << " never ran";
  }
  // The event log: the teach button's transition first, the orderly stop last.
  std::ifstream log(report->event_log);
  std::string line, first, last;
  while (std::getline(log, line)) {
    if (first.empty()) first = line;
    last = line;
  }
  ASSERT_FALSE(first.empty());
  EXPECT_EQ(nlohmann::json::parse(first)["to"], "TEACH");
  EXPECT_EQ(nlohmann::json::parse(last)["kind"], "shutdown");
  for (const auto& [line_name, use] : report->outputs) EXPECT_FALSE(use.on_at_end) << line_name;
}

}  // namespace
