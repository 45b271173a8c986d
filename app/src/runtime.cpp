#include "vigil/app/runtime.hpp"

#include <memory>
#include <optional>
#include <sstream>
#include <utility>

#include <spdlog/spdlog.h>
#include <opencv2/core.hpp>

#include "vigil/app/firmware.hpp"
#include "vigil/app/hardware.hpp"
#include "vigil/app/sim_hardware.hpp"
#include "vigil/app/task_table.hpp"
#include "vigil/rtos/lockstep_scheduler.hpp"
#include "vigil/rtos/memory_lock.hpp"
#include "vigil/rtos/rt_task.hpp"

namespace vigil::app {

namespace {

using rtos::TimeNs;
constexpr TimeNs kWorldPeriodNs = 10'000'000;  // the simulated world's physics step
constexpr std::size_t kPrefaultStackBytes = 256 * 1024;
constexpr TimeNs kStatsLogPeriodNs = 60'000'000'000;

rtos::PeriodicTaskSpec specOf(const TaskEntry& t) {
  return {std::string(t.name), t.priority, t.period_ns, t.phase_ns};
}

std::string describe(const MissionTransition& t) {
  std::string s = std::string(toString(t.from)) + " -> " + std::string(toString(t.to)) + " (" +
                  std::string(toString(t.cause));
  if (!t.detail.view().empty()) s += ": " + std::string(t.detail.view());
  return s + ")";
}

// Lockstep: what a task body cost in wall time goes into the same
// statistics the real-time tasks keep (no jitter: releases are exact).
class WallTimer {
 public:
  WallTimer(rtos::TaskStats& stats, const rtos::Clock& wall) : stats_(&stats), wall_(&wall) {}
  template <typename F>
  void run(TimeNs release_ns, TimeNs period_ns, F body) {
    const TimeNs t0 = wall_->now();
    body();
    stats_->recordCycle(release_ns, release_ns, release_ns + (wall_->now() - t0), release_ns + period_ns, 0);
  }

 private:
  rtos::TaskStats* stats_;
  const rtos::Clock* wall_;
};

// The ordered end of a run: base stopped, outputs off, the log told.
void shutDown(Firmware& fw, const FirmwareDevices& devices, TimeNs now_ns, const std::string& why) {
  devices.base->send({now_ns, 0.0, 0.0});
  if (devices.outputs != nullptr)
    for (auto line :
         {drivers::GpioOutput::kAlarmLamp, drivers::GpioOutput::kFaultLamp, drivers::GpioOutput::kSiren})
      devices.outputs->set(line, false, now_ns);
  fw.logNote(now_ns, "shutdown", why);
}

void finish(RunReport& report, const Firmware& fw, const SimHardware* sim) {
  report.final_state = fw.state();
  for (const MissionTransition& t : fw.transitions()) {
    report.transitions.push_back(describe(t));
    if (t.cause == MissionInput::kEndOfRoute) report.route_completed = true;
  }
  report.alarms = fw.alarms().size();
  report.event_log = fw.eventLogPath();
  if (sim != nullptr) {
    for (auto line :
         {drivers::GpioOutput::kAlarmLamp, drivers::GpioOutput::kFaultLamp, drivers::GpioOutput::kSiren})
      report.outputs[drivers::toString(line)] = {sim->outputs().activations(line), sim->outputs().get(line)};
    report.operator_phase = std::string(toString(sim->phase()));
    report.alarm_truth = sim->scoreAlarms(fw.alarms(), fw.anomalyPanorama());
    if (!sim->note().empty()) report.notes.push_back("simulated operator: " + sim->note());
  }
}

// The control and safety bodies as both runtimes run them: the body, the
// control task's deadline report, the test hooks around them.
std::function<void(TimeNs)> controlBody(Firmware& fw, const rtos::Clock& clock, const RunOptions& options) {
  return [&fw, &clock, &options](TimeNs release) {
    if (options.around_control) options.around_control(true);
    fw.control(release);
    fw.controlFinished(release, clock.now());
    if (options.around_control) options.around_control(false);
  };
}

std::function<void(TimeNs)> safetyBody(Firmware& fw, const RunOptions& options) {
  return [&fw, &options](TimeNs release) {
    if (options.around_safety) options.around_safety(true);
    fw.safety(release);
    // Fed by the safety task itself, after its checks: the watchdog then
    // proves that the task which stops the robot still runs (a deadlock or
    // a higher task hogging the CPU starves it, systemd restarts us).
    if (options.notifier != nullptr) options.notifier->feedWatchdog();
    if (options.around_safety) options.around_safety(false);
  };
}

bool stopRequested(const RunOptions& o) {
  return o.stop != nullptr && o.stop->load(std::memory_order_acquire);
}

Expected<RunReport> runLockstep(const RobotConfig& config, const RunOptions& options) {
  const rtos::MonotonicClock wall;
  const TimeNs wall0 = wall.now();
  rtos::ManualClock clock(0);
  auto sim = SimHardware::create(config, clock);
  if (!sim) return sim.error();
  SimHardware& hw = **sim;
  const FirmwareDevices devices = hw.devices();
  auto created = Firmware::create(config.firmware, devices);
  if (!created) return created.error();
  Firmware& fw = **created;
  hw.attach(fw);

  const auto table = taskTable(config.firmware.tasks);
  std::array<rtos::TaskStats, kTaskCount> stats;
  rtos::LockstepScheduler scheduler(clock);
  scheduler.add({"world", 100, kWorldPeriodNs, 0}, [&](TimeNs now) { hw.step(now); });
  for (const TaskEntry& t : table) {
    WallTimer timer(stats[static_cast<std::size_t>(t.id)], wall);
    std::function<void(TimeNs)> body;
    switch (t.id) {
      case TaskId::kControl:
        body = controlBody(fw, clock, options);
        break;
      case TaskId::kSafety:
        body = safetyBody(fw, options);
        break;
      case TaskId::kIo:
        body = [&fw](TimeNs now) { fw.io(now); };
        break;
      case TaskId::kAnomaly:
        body = [&fw](TimeNs now) { fw.anomaly(now); };
        break;
      case TaskId::kTelemetry:
        body = [](TimeNs) {};
        break;
    }
    scheduler.add(specOf(t), [timer, body, period = t.period_ns](TimeNs now) mutable {
      timer.run(now, period, [&] { body(now); });
    });
  }

  const TimeNs end_ns = options.duration_s > 0.0 ? static_cast<TimeNs>(options.duration_s * 1e9) : 0;
  std::optional<TimeNs> done_at;
  std::string why = "duration reached";
  if (options.notifier != nullptr) options.notifier->ready();
  for (;;) {
    scheduler.runUntil(clock.now() + 100'000'000);
    if (stopRequested(options)) {
      why = "stop requested";
      break;
    }
    if (end_ns > 0 && clock.now() >= end_ns) break;
    if (hw.scriptDone() && !done_at) done_at = clock.now();
    if (done_at && clock.now() - *done_at >= static_cast<TimeNs>(options.linger_s * 1e9)) {
      why = "simulated operator done";
      break;
    }
  }
  if (options.notifier != nullptr) options.notifier->stopping();
  fw.io(clock.now());  // what is pending goes to the log first
  shutDown(fw, devices, clock.now(), why);

  RunReport report;
  report.realtime = false;
  report.firmware_s = static_cast<double>(clock.now()) / 1e9;
  report.wall_s = static_cast<double>(wall.now() - wall0) / 1e9;
  for (const TaskEntry& t : table)
    report.tasks.push_back(
        {std::string(t.name), t.priority, false, stats[static_cast<std::size_t>(t.id)].snapshot().summary()});
  finish(report, fw, &hw);
  return report;
}

Expected<RunReport> runRealtime(const RobotConfig& config, const RunOptions& options) {
  RunReport report;
  report.realtime = true;
  const rtos::MemoryLockResult locked = rtos::lockMemory();
  if (!locked.locked) report.notes.push_back("memory not locked: " + locked.message);
  rtos::MonotonicClock clock;
  const TimeNs wall0 = clock.now();
  std::unique_ptr<SimHardware> sim;
  std::unique_ptr<HardwareDevices> hardware;
  FirmwareDevices devices;
  if (config.realBase()) {
    // The robot's own devices, configured and activated before any task
    // runs (the Pioneer's handshake blocks here, bounded).
    std::vector<std::string> warnings;
    auto h = HardwareDevices::create(config, clock, &warnings);
    if (!h) return makeError(config.source.string() + ": " + h.error().message);
    hardware = std::move(*h);
    devices = hardware->devices();
    spdlog::info("devices: {}", hardware->describe());
    for (auto& w : warnings) report.notes.push_back(std::move(w));
  } else {
    auto s = SimHardware::create(config, clock);
    if (!s) return s.error();
    sim = std::move(*s);
    devices = sim->devices();
  }
  auto created = Firmware::create(config.firmware, devices);
  if (!created) return created.error();
  Firmware& fw = **created;
  if (sim) sim->attach(fw);

  const auto table = taskTable(config.firmware.tasks);
  const rtos::ThreadPlacement placement{-1, 0, kPrefaultStackBytes};
  const TimeNs epoch = clock.now() + 50'000'000;  // every task on one time grid
  std::vector<std::unique_ptr<rtos::PeriodicTask>> periodic;
  std::unique_ptr<rtos::TriggeredTask> anomaly;
  std::vector<std::pair<std::string, const rtos::RtTaskStatus*>> statuses;
  // The simulated world is not part of the firmware: an ordinary thread.
  if (sim)
    periodic.push_back(
        std::make_unique<rtos::PeriodicTask>(rtos::PeriodicTaskSpec{"world", 0, kWorldPeriodNs, 0}, clock,
                                             [&](TimeNs) { sim->step(clock.now()); }));
  for (const TaskEntry& t : table) {
    switch (t.id) {
      case TaskId::kControl:
        periodic.push_back(std::make_unique<rtos::PeriodicTask>(specOf(t), clock,
                                                                controlBody(fw, clock, options), placement));
        break;
      case TaskId::kSafety:
        periodic.push_back(
            std::make_unique<rtos::PeriodicTask>(specOf(t), clock, safetyBody(fw, options), placement));
        break;
      case TaskId::kIo:
        periodic.push_back(std::make_unique<rtos::PeriodicTask>(
            specOf(t), clock, [&](TimeNs now) { fw.io(now); }, placement));
        break;
      case TaskId::kAnomaly:
        anomaly = std::make_unique<rtos::TriggeredTask>(
            rtos::RtTaskConfig{std::string(t.name), t.priority, placement}, clock,
            [&](TimeNs) { fw.anomaly(clock.now()); }, t.budget_ns);
        break;
      case TaskId::kTelemetry:
        // The statistics, readable while the tasks run: a line per minute in
        // the log (the lowest priority reads them, as TaskStats asks).
        periodic.push_back(std::make_unique<rtos::PeriodicTask>(
            specOf(t), clock,
            [&periodic, &clock, next = clock.now() + kStatsLogPeriodNs](TimeNs) mutable {
              if (clock.now() < next) return;
              next += kStatsLogPeriodNs;
              for (const auto& task : periodic) {
                if (task->spec().name != "control" && task->spec().name != "safety") continue;
                const auto st = task->stats().snapshot().summary();
                spdlog::info("{}: {} releases, {} deadline misses, jitter p99 {} us, compute p99 {} us",
                             task->spec().name, st.releases, st.deadline_misses, st.jitter_p99_ns / 1000,
                             st.compute_p99_ns / 1000);
              }
            },
            placement));
        break;
    }
  }
  rtos::TriggeredTask* anomaly_task = anomaly.get();
  fw.setAnomalyTrigger([anomaly_task] { anomaly_task->notify(); });

  // Start the lowest first, so that no task runs before those it feeds.
  const rtos::RtTaskStatus& anomaly_status = anomaly->start();
  statuses.emplace_back("anomaly", &anomaly_status);
  for (auto it = periodic.rbegin(); it != periodic.rend(); ++it)
    statuses.emplace_back((*it)->spec().name, &(*it)->start(epoch));
  bool fell_back_noted = false;
  for (const auto& [name, st] : statuses)
    if (st->fell_back && !fell_back_noted) {
      report.notes.push_back("real-time priorities refused, ordinary scheduling: " + st->message);
      fell_back_noted = true;
    }
  for (const auto& note : report.notes) spdlog::warn("{}", note);
  // Every task runs: start-up is over for the service manager (its
  // watchdog is armed from here on).
  if (options.notifier != nullptr) options.notifier->ready();

  const TimeNs start = clock.now();
  std::optional<TimeNs> done_at;
  std::string why = "duration reached";
  for (;;) {
    clock.sleepUntil(clock.now() + 50'000'000);
    const TimeNs now = clock.now();
    if (stopRequested(options)) {
      why = "stop requested";
      break;
    }
    if (options.duration_s > 0.0 && static_cast<double>(now - start) / 1e9 >= options.duration_s) break;
    if (sim && sim->scriptDone() && !done_at) done_at = now;
    if (done_at && now - *done_at >= static_cast<TimeNs>(options.linger_s * 1e9)) {
      why = "simulated operator done";
      break;
    }
  }
  if (options.notifier != nullptr) options.notifier->stopping();
  // Highest first: control stops commanding before the others go.
  for (auto& p : periodic) p->requestStop();
  anomaly->requestStop();
  for (auto& p : periodic) p->join();
  anomaly->join();
  fw.io(clock.now());
  shutDown(fw, devices, clock.now(), why);
  // Then the devices' own end: motors off, the Pioneer's STOP + CLOSE,
  // outputs off (the firmware's tasks are gone, nothing sends any more).
  if (hardware) hardware->stop();

  report.firmware_s = static_cast<double>(clock.now() - start) / 1e9;
  report.wall_s = static_cast<double>(clock.now() - wall0) / 1e9;
  for (const TaskEntry& t : table) {
    if (t.id == TaskId::kAnomaly) {
      report.tasks.push_back({std::string(t.name), t.priority, anomaly->status().realtime,
                              anomaly->stats().snapshot().summary()});
      continue;
    }
    for (const auto& p : periodic)
      if (p->spec().name == t.name)
        report.tasks.push_back(
            {std::string(t.name), t.priority, p->status().realtime, p->stats().snapshot().summary()});
  }
  finish(report, fw, sim.get());
  return report;
}

}  // namespace

std::string runMismatch(const RobotConfig& config) {
  if (config.realBase()) {
    // A real base: every device is the robot's own (HardwareDevices); a
    // simulated camera, pad or GPIO has no world behind a real base.
    if (std::string why = hardwareMismatch(config); !why.empty()) return why;
    if (!config.realtime)
      return "[tasks] realtime = false is for simulation only (lockstep has no clock for real devices)";
    return {};
  }
  // A simulated base: the simulated world (SimHardware) owns every device,
  // its camera included (a real camera would be silently replaced).
  if (config.camera.backend != "sim")
    return "[camera] backend = \"" + config.camera.backend +
           "\" needs a real base ([base] backend = \"pioneer\" or \"agilex\"); with [base] backend = \"" +
           config.base.backend + "\" the simulated world renders the camera: use \"sim\"";
  if (config.joystick.backend == "evdev")
    return "[joystick] backend = \"evdev\" needs a real base ([base] backend = \"pioneer\" or "
           "\"agilex\"); with [base] backend = \"" +
           config.base.backend + "\" use \"scripted\" or \"none\"";
  if (config.gpio.backend == "gpiod")
    return "[gpio] backend = \"gpiod\" needs a real base ([base] backend = \"pioneer\" or \"agilex\"); "
           "with [base] backend = \"" +
           config.base.backend + "\" use \"sim\" or \"none\"";
  return {};
}

Expected<RunReport> runFirmware(const RobotConfig& config, const RunOptions& options) {
  // OpenCV's own worker threads would run the control task's image work at
  // their priority, not the task's (a priority inversion), and make a
  // lockstep run depend on the machine: every task computes on its thread.
  cv::setNumThreads(1);
  if (const std::string why = runMismatch(config); !why.empty())
    return makeError(config.source.string() + ": " + why);
  // (A real base has realtime = true: runMismatch() refused the others.)
  return config.realtime ? runRealtime(config, options) : runLockstep(config, options);
}

std::string formatRunStats(const RunReport& report) {
  std::vector<std::pair<std::string, rtos::TaskStatsSummary>> rows;
  std::string scheduling;
  for (const TaskReport& t : report.tasks) {
    rows.emplace_back(t.name, t.stats);
    if (report.realtime)
      scheduling += (scheduling.empty() ? "" : ", ") + t.name + " " +
                    (t.realtime ? "FIFO " + std::to_string(t.priority) : std::string("OTHER"));
  }
  std::string out = rtos::formatStatsTable(rows);
  if (!scheduling.empty()) out += "scheduling: " + scheduling + "\n";
  return out;
}

}  // namespace vigil::app
