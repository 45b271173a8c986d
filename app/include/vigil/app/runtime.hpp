#pragma once
// `vigil run`: the firmware as it runs on the robot — the task table on
// real-time threads (or, for simulation, in the lockstep scheduler), the
// devices the configuration names, the event log, and an orderly stop.
//
// Real time: every task of app/task_table.hpp is a PeriodicTask (the anomaly
// task a TriggeredTask woken by each frame hand-over) at its SCHED_FIFO
// priority, where the process may use it; memory is locked and each task's
// stack prefaulted before the first cycle. Lockstep (tasks.realtime = false,
// simulation only): the same bodies in the deterministic scheduler, as fast
// as the computer allows.
//
// Under systemd (RunOptions::notifier): READY=1 when the tasks run, the
// watchdog fed by the safety task, STOPPING=1 when the stop begins.
//
// Stop: when the duration is over, when `stop` becomes true (SIGINT /
// SIGTERM in `vigil run`) or when the simulated operator is done. Then the
// tasks end their cycle, the base gets a zero command, lamps and siren go
// off, the event log gets a "shutdown" line and is closed.
#include <atomic>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "vigil/app/mission.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/service_notify.hpp"
#include "vigil/rtos/task_stats.hpp"

namespace vigil::app {

struct RunOptions {
  double duration_s = 0.0;  // 0: until stopped (or the simulated operator is done)
  const std::atomic<bool>* stop = nullptr;
  // Lockstep only: stop this long after the simulated operator is done (the
  // io task writes what is left).
  double linger_s = 1.0;
  // Called on the task's thread right before and after each control and
  // safety body (true: before) — for tests that count what the bodies do
  // (heap allocations). Must not block.
  std::function<void(bool before)> around_control;
  std::function<void(bool before)> around_safety;
  // The service manager (vigil.service, Type=notify): READY=1 once every
  // task runs, WATCHDOG=1 from the safety task's body (inside the
  // around_safety window, so the allocation count covers it), STOPPING=1
  // when the stop begins. Null, or disabled outside systemd: nothing sent.
  rtos::ServiceNotifier* notifier = nullptr;
};

struct TaskReport {
  std::string name;
  int priority = 0;
  bool realtime = false;  // ran SCHED_FIFO (false: lockstep, or the fallback)
  rtos::TaskStatsSummary stats;
};

struct RunReport {
  bool realtime = false;           // threads (true) or lockstep (false)
  std::vector<std::string> notes;  // scheduling fallbacks, memory locking, the operator's note
  double firmware_s = 0.0;         // on the firmware's clock
  double wall_s = 0.0;
  std::vector<TaskReport> tasks;
  MissionState final_state = MissionState::kIdle;
  std::vector<std::string> transitions;  // "FROM -> TO (cause: detail)"
  std::size_t alarms = 0;
  bool route_completed = false;  // a patrol reached the end of the route
  std::string operator_phase;    // simulation: where the operator's script got to
  std::filesystem::path event_log;
  // Simulation: per GPIO output (alarm_lamp, fault_lamp, siren), how often it
  // went on and whether it was on at the end.
  struct OutputUse {
    int activations = 0;
    bool on_at_end = false;
  };
  std::map<std::string, OutputUse> outputs;
  // Simulation: the alarms scored against the world's ground truth.
  struct AlarmTruth {
    int suitcase = 0;
    int person = 0;
    int unattributed = 0;  // false alarms
    int unscored = 0;      // frame older than the simulator's pose history
  };
  std::optional<AlarmTruth> alarm_truth;
};

Expected<RunReport> runFirmware(const RobotConfig& config, const RunOptions& options);

// Why runFirmware() refuses `config` before opening anything ("" when it
// would run it): simulated and real devices mixed, or lockstep with real
// devices. `vigil doctor` refuses the same files as a bad configuration.
std::string runMismatch(const RobotConfig& config);

// The per-task table `vigil run --stats` prints (times in microseconds).
std::string formatRunStats(const RunReport& report);

}  // namespace vigil::app
