// `vigil run`'s runtime in lockstep against the simulated world: a
// button-driven teach and patrol end to end (asserted from the event log and
// the GPIO outputs), and no heap allocation in the control and safety task
// bodies of the running firmware; the service manager told READY=1,
// WATCHDOG=1 from the safety body (allocation-free) and STOPPING=1.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "allocation_counter.hpp"
#include "cli_runner.hpp"
#include "fake_service_manager.hpp"
#include "test_data.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/app/runtime.hpp"

namespace {

using vigil::app::MissionState;
using vigil::test::kOptimisedBuild;

vigil::app::RobotConfig simConfig(const std::filesystem::path& dir, const std::string& world, bool realtime,
                                  const std::string& anomalies = "all") {
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string text = "[robot]\nroute_file = \"" + (dir / "route.vgr").string() + "\"\nevents_dir = \"" +
                           (dir / "events").string() +
                           "\"\n[tasks]\nrealtime = " + (realtime ? "true" : "false") +
                           "\n[sim]\nworld = \"" + world + "\"\nanomalies = \"" + anomalies + "\"\n";
  auto c =
      vigil::app::parseRobotConfig(text, "test.toml", std::filesystem::path(VIGIL_SOURCE_DIR) / "config");
  EXPECT_TRUE(c) << c.error().message;
  return *c;
}

// Counts the bodies, and those that allocated, around which it is called.
struct BodyAllocations {
  std::uint64_t bodies = 0;
  std::uint64_t allocating = 0;
  std::optional<vigil::test::AllocationScope> scope;
  void around(bool before) {
    if (before) {
      scope.emplace();
      return;
    }
    const auto n = scope->count();
    scope.reset();
    ++bodies;
    if (n > 0) ++allocating;
  }
};

std::vector<nlohmann::json> events(const std::filesystem::path& log) {
  std::vector<nlohmann::json> out;
  std::ifstream in(log);
  for (std::string line; std::getline(in, line);) out.push_back(nlohmann::json::parse(line));
  return out;
}

// Issue 5's end-to-end run: teach button, the route driven with the pad,
// teach button, patrol button, an alarm on the suitcase left in the
// corridor, reset button, the route completed.
TEST(Runtime, ButtonDrivenTeachAndPatrolAlarmsOnTheSuitcaseAndNoAllocationInTheLoop) {
  if (!kOptimisedBuild) GTEST_SKIP() << "closed-loop patrols run in the release build (make test-release)";
  const auto dir = vigil::test::scratchDir("runtime_corridor");
  const auto config = simConfig(dir, "corridor", false, "suitcase");

  // Allocations per control and per safety body.
  BodyAllocations control, safety;
  vigil::app::RunOptions options;
  options.around_control = [&](bool before) { control.around(before); };
  options.around_safety = [&](bool before) { safety.around(before); };
  auto report = vigil::app::runFirmware(config, options);
  ASSERT_TRUE(report) << report.error().message;
  for (const auto& t : report->transitions) std::printf("  %s\n", t.c_str());

  // The simulated operator did it all with the buttons.
  EXPECT_EQ(report->operator_phase, "done") << (report->notes.empty() ? "" : report->notes.back());
  EXPECT_TRUE(report->route_completed);
  EXPECT_EQ(report->final_state, MissionState::kIdle);
  std::vector<std::string> flow;
  int alarms_raised = 0, resets = 0;
  std::string last_kind;
  for (const auto& e : events(report->event_log)) {
    last_kind = e["kind"];
    if (e["kind"] == "alarm") {
      EXPECT_TRUE(
          std::filesystem::exists(report->event_log.parent_path() / e["snapshot"].get<std::string>()));
      continue;
    }
    if (e["kind"] != "transition") continue;
    const std::string step = e["from"].get<std::string>() + ">" + e["to"].get<std::string>() + " (" +
                             e["cause"].get<std::string>() + ")";
    if (step == "PATROL>ALARM (anomaly alarm)") ++alarms_raised;
    if (step == "ALARM>PATROL (reset button)") ++resets;
    if (flow.empty() || flow.back() != step) flow.push_back(step);
  }
  EXPECT_EQ(last_kind, "shutdown");
  ASSERT_GE(flow.size(), 5u);
  EXPECT_EQ(flow[0], "IDLE>TEACH (teach button)");
  EXPECT_EQ(flow[1], "TEACH>IDLE (route saved)");
  EXPECT_EQ(flow[2], "IDLE>PATROL (patrol button)");
  EXPECT_EQ(flow.back(), "PATROL>IDLE (end of route)");
  EXPECT_EQ(alarms_raised, 1) << "one suitcase, one alarm";
  EXPECT_EQ(resets, alarms_raised) << "the operator resets each alarm";
  // ... and it is on the suitcase: the simulator's truth at the alarm's frame.
  ASSERT_TRUE(report->alarm_truth);
  EXPECT_EQ(report->alarm_truth->suitcase, 1);
  EXPECT_EQ(report->alarm_truth->unattributed, 0);
  EXPECT_EQ(report->alarm_truth->unscored, 0);
  // Lamp and siren once per alarm, everything off at the end.
  EXPECT_EQ(report->outputs.at("siren").activations, alarms_raised);
  EXPECT_EQ(report->outputs.at("alarm_lamp").activations, alarms_raised);
  for (const auto& [line, use] : report->outputs) EXPECT_FALSE(use.on_at_end) << line;

  // No heap in the loop: every control and safety body of the whole run
  // (teach, patrol, alarms), from the first.
  std::printf(
      "control bodies %llu (%llu allocating), safety bodies %llu (%llu allocating)\n",
      static_cast<unsigned long long>(control.bodies), static_cast<unsigned long long>(control.allocating),
      static_cast<unsigned long long>(safety.bodies), static_cast<unsigned long long>(safety.allocating));
  EXPECT_GE(control.bodies, 1000u);
  EXPECT_EQ(control.allocating, 0u);
  EXPECT_EQ(safety.allocating, 0u);
}

TEST(Runtime, WatchdogFedFromTheSafetyBodyWithoutAllocating) {
  // Lockstep: one thread, so the process-wide counter armed around each
  // safety body sees that body alone (the fake manager's reader allocates
  // nothing). The feed is inside the window (runtime.cpp, safetyBody).
  const auto dir = vigil::test::scratchDir("runtime_watchdog");
  const auto config = simConfig(dir, "lab", false);
  vigil::test::FakeServiceManager manager;
  // 4 ms: a feed every 2 ms of wall time, so most safety bodies send one.
  vigil::rtos::ServiceNotifier notifier(manager.address(), 4 * vigil::rtos::kNsPerMs);
  ASSERT_TRUE(notifier.watchdogEnabled()) << notifier.message();
  manager.drain();
  BodyAllocations safety;
  vigil::app::RunOptions options;
  options.duration_s = 3.0;  // firmware time: 150 safety bodies
  options.notifier = &notifier;
  options.around_safety = [&](bool before) { safety.around(before); };
  auto report = vigil::app::runFirmware(config, options);
  ASSERT_TRUE(report) << report.error().message;
  manager.stopDrain();
  const auto& got = manager.counts();
  std::printf("safety bodies %llu (%llu allocating); %d WATCHDOG=1 sent and received, %llu not sent\n",
              static_cast<unsigned long long>(safety.bodies),
              static_cast<unsigned long long>(safety.allocating), got.watchdog.load(),
              static_cast<unsigned long long>(notifier.sendFailures()));
  EXPECT_GE(safety.bodies, 150u);
  EXPECT_EQ(safety.allocating, 0u);
  EXPECT_GE(got.watchdog.load(), 1);
  EXPECT_EQ(static_cast<std::uint64_t>(got.watchdog.load()), notifier.watchdogsSent());
  EXPECT_EQ(got.ready.load(), 1);
  EXPECT_EQ(got.stopping.load(), 1);
  EXPECT_EQ(got.other.load(), 0);
  EXPECT_LT(got.first_ready_at.load(), got.stopping_at.load());
}

TEST(Runtime, TellsTheServiceManagerReadyWatchdogStopping) {
  // `vigil run` as vigil.service runs it: $NOTIFY_SOCKET and $WATCHDOG_USEC
  // set (WatchdogSec=0.2 here), the firmware on threads; SIGTERM 1.5 s after
  // READY=1 (start-up takes from 0.5 s to several under a loaded machine).
  const auto dir = vigil::test::scratchDir("runtime_notify");
  const auto config = simConfig(dir, "lab", true);
  std::ofstream(dir / "robot.toml") << vigil::app::formatRobotConfig(config);
  vigil::test::FakeServiceManager manager;
  manager.drain();
  // The child's environment and output, made before it exists (posix_spawn).
  std::vector<std::string> env_strings = {"NOTIFY_SOCKET=" + manager.address(), "WATCHDOG_USEC=200000"};
  for (char** e = environ; *e != nullptr; ++e)
    if (std::strncmp(*e, "NOTIFY_SOCKET=", 14) != 0 && std::strncmp(*e, "WATCHDOG_", 9) != 0)
      env_strings.emplace_back(*e);
  std::vector<char*> envp;
  for (auto& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);
  const std::string binary = VIGIL_BINARY, config_path = (dir / "robot.toml").string();
  const std::string out_path = (dir / "out.txt").string();
  std::vector<std::string> args_strings = {"vigil", "run", "--config", config_path};
  std::vector<char*> argv;
  for (auto& a : args_strings) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = -1;
  ASSERT_EQ(posix_spawn(&pid, binary.c_str(), &actions, nullptr, argv.data(), envp.data()), 0);
  posix_spawn_file_actions_destroy(&actions);
  const auto& got = manager.counts();
  for (int i = 0; i < 600 && got.ready.load() == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const int watchdogs_at_ready = got.watchdog.load();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ::kill(pid, SIGTERM);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  manager.stopDrain();
  const std::string out = vigil::test::slurp(out_path);
  ASSERT_TRUE(WIFEXITED(status)) << out;
  EXPECT_EQ(WEXITSTATUS(status), 0) << out;
  EXPECT_NE(out.find("watchdog every 200 ms"), std::string::npos) << out;
  std::printf("READY=1 x%d, WATCHDOG=1 x%d (%d in the 1.5 s after READY), STOPPING=1 x%d\n", got.ready.load(),
              got.watchdog.load(), got.watchdog.load() - watchdogs_at_ready, got.stopping.load());
  EXPECT_EQ(got.ready.load(), 1) << out;
  EXPECT_EQ(got.stopping.load(), 1) << out;
  // Every 100 ms: about 15 in the 1.5 s; 5 leaves room for a loaded machine.
  EXPECT_GE(got.watchdog.load() - watchdogs_at_ready, 5) << out;
  EXPECT_EQ(got.other.load(), 0);
  EXPECT_LT(got.first_ready_at.load(), got.stopping_at.load());
}

TEST(Runtime, SigtermStopsInOrder) {
  // `vigil run` as the service manager stops it: SIGTERM after 3 s.
  const auto dir = vigil::test::scratchDir("runtime_sigterm");
  const auto config = simConfig(dir, "lab", true);
  std::ofstream(dir / "robot.toml") << vigil::app::formatRobotConfig(config);
  const std::string cmd = "timeout --preserve-status -s TERM 3 '" + std::string(VIGIL_BINARY) +
                          "' run --config '" + (dir / "robot.toml").string() + "' > '" +
                          (dir / "out.txt").string() + "' 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << vigil::test::slurp(dir / "out.txt");
  const auto log = events(dir / "events" / "events.jsonl");
  ASSERT_FALSE(log.empty());
  EXPECT_EQ(log.back()["kind"], "shutdown");
  EXPECT_EQ(log.back()["detail"], "stop requested");
  const std::string out = vigil::test::slurp(dir / "out.txt");
  EXPECT_NE(out.find("final state"), std::string::npos) << out;
}

}  // namespace
