// vigil run: the firmware, button-driven, until stopped.
//
//   vigil run --config F [--duration S] [--stats] [--json OUT]
//
// SIGINT / SIGTERM stop it in order: tasks end their cycle, the base gets a
// zero command, lamps and siren go off, the event log is closed.
//
// Started by systemd (vigil.service, Type=notify, $NOTIFY_SOCKET set): it
// says READY=1 once the tasks run and the safety task feeds WatchdogSec.
#include <atomic>
#include <csignal>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "vigil/app/cli.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/app/runtime.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "run";

std::atomic<bool> g_stop{false};  // the only thing a signal handler may touch
extern "C" void onStopSignal(int) {
  g_stop.store(true);
}

struct RunCliOptions {
  std::string config;
  double duration_s = 0.0;
  bool stats = false;
  std::string json;
};

double us(rtos::TimeNs ns) {
  return static_cast<double>(ns) / 1e3;
}

nlohmann::json toJson(const RunReport& r) {
  nlohmann::json j;
  j["realtime"] = r.realtime;
  j["firmware_s"] = r.firmware_s;
  j["wall_s"] = r.wall_s;
  j["final_state"] = std::string(toString(r.final_state));
  j["route_completed"] = r.route_completed;
  j["alarms"] = r.alarms;
  j["transitions"] = r.transitions;
  j["notes"] = r.notes;
  j["operator"] = r.operator_phase;
  j["event_log"] = r.event_log.string();
  if (r.alarm_truth)
    j["alarm_truth"] = {{"suitcase", r.alarm_truth->suitcase},
                        {"person", r.alarm_truth->person},
                        {"unattributed", r.alarm_truth->unattributed},
                        {"unscored", r.alarm_truth->unscored}};
  for (const TaskReport& t : r.tasks) {
    const auto& s = t.stats;
    j["tasks"][t.name] = {
        {"priority", t.priority},
        {"realtime", t.realtime},
        {"releases", s.releases},
        {"deadline_misses", s.deadline_misses},
        {"skipped_releases", s.skipped_releases},
        {"jitter_us",
         {{"p50", us(s.jitter_p50_ns)}, {"p99", us(s.jitter_p99_ns)}, {"max", us(s.jitter_max_ns)}}},
        {"compute_us",
         {{"p50", us(s.compute_p50_ns)}, {"p99", us(s.compute_p99_ns)}, {"max", us(s.compute_max_ns)}}}};
  }
  return j;
}

int runCli(const RunCliOptions& opt) {
  if (opt.duration_s < 0.0) return badInput(kName, "--duration must be >= 0");
  auto config = loadRobotConfig(opt.config);
  if (!config) return badInput(kName, config.error().message);
  spdlog::set_level(spdlog::level::info);  // transitions, faults, counters: the robot's log
  std::signal(SIGINT, onStopSignal);
  std::signal(SIGTERM, onStopSignal);
  rtos::ServiceNotifier notifier = rtos::ServiceNotifier::fromEnvironment();
  if (!notifier.message().empty()) spdlog::warn("service manager: {}", notifier.message());
  if (notifier.watchdogEnabled())
    spdlog::info("service manager: watchdog every {} ms, fed by the safety task",
                 notifier.watchdogIntervalNs() / 1'000'000);
  RunOptions run;
  run.duration_s = opt.duration_s;
  run.stop = &g_stop;
  run.notifier = &notifier;
  auto report = runFirmware(*config, run);
  if (!report) return badInput(kName, report.error().message);
  const RunReport& r = *report;
  std::cout << "vigil run: " << config->name << ", " << (r.realtime ? "real-time threads" : "lockstep")
            << ", " << r.firmware_s << " s (" << r.wall_s << " s wall)\n";
  for (const std::string& n : r.notes) std::cout << "  note: " << n << "\n";
  for (const std::string& t : r.transitions) std::cout << "  " << t << "\n";
  std::cout << "  final state " << toString(r.final_state) << ", " << r.alarms << " alarm(s), route "
            << (r.route_completed ? "completed" : "not completed");
  if (!r.operator_phase.empty()) std::cout << ", simulated operator " << r.operator_phase;
  if (r.alarm_truth && r.alarms > 0)
    std::cout << "\n  alarms against the simulated truth: suitcase " << r.alarm_truth->suitcase << ", person "
              << r.alarm_truth->person << ", on nothing " << r.alarm_truth->unattributed
              << (r.alarm_truth->unscored > 0 ? ", unscored " + std::to_string(r.alarm_truth->unscored) : "");
  std::cout << "\n  event log " << r.event_log.string() << "\n";
  if (opt.stats) std::cout << formatRunStats(r);
  // The statistics are kept with the events: what the tasks did this run.
  if (!r.event_log.empty())
    std::ofstream(r.event_log.parent_path() / "run-report.json") << toJson(r).dump(2) << "\n";
  if (!opt.json.empty()) {
    std::ofstream out(opt.json);
    out << toJson(r).dump(2) << "\n";
    if (!out) return badInput(kName, "cannot write " + opt.json);
  }
  return kExitOk;
}

}  // namespace

Command addRunCommand(CLI::App& app) {
  auto opt = std::make_shared<RunCliOptions>();
  auto* sub = app.add_subcommand(kName, "Run the firmware (button-driven teach / patrol) until stopped");
  sub->add_option("--config", opt->config, "Robot configuration (TOML), e.g. config/sim-realtime.toml")
      ->required();
  sub->add_option("--duration", opt->duration_s, "Stop after this many seconds (default: run until stopped)");
  sub->add_flag("--stats", opt->stats, "Print per-task release jitter, compute time and deadline misses");
  sub->add_option("--json", opt->json, "Write the run's report (tasks' statistics, transitions) as JSON");
  return {sub, [opt] { return runCli(*opt); }};
}

}  // namespace vigil::app
