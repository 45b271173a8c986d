#pragma once
// The firmware's task table (docs/architecture.md "Tasks"), declared once:
// the lockstep simulation, the test rigs and `vigil run` on real-time
// threads all build their tasks from it.
//
//   task       priority  release                           budget (one x86 core)
//   control    90        camera rate (15 Hz; 1-30)         <= 1 ms at 720x128
//   safety     80        50 Hz                             <= 50 us
//   io         50        20 Hz (buttons, files, outputs)
//   anomaly    40        the latest frame pair (drops)     <= 10 ms at 720x128
//   telemetry  10        5 Hz
//
// Priorities are SCHED_FIFO priorities where the process may use them, and
// the lockstep scheduler's order at equal release times. The anomaly task is
// triggered by the control task on the robot; in lockstep it is released at
// the control rate, half a period after control, which is when a real one
// would have picked the frame up.
#include <array>
#include <cmath>
#include <cstdint>
#include <string_view>

namespace vigil::app {

enum class TaskId : std::uint8_t { kControl, kSafety, kIo, kAnomaly, kTelemetry };
constexpr std::size_t kTaskCount = 5;

struct TaskRates {
  double control_hz = 15.0;
  double safety_hz = 50.0;
  double io_hz = 20.0;
  double telemetry_hz = 5.0;
};

struct TaskEntry {
  TaskId id = TaskId::kControl;
  std::string_view name;
  int priority = 0;
  std::int64_t period_ns = 0;  // the anomaly task: the control period (its trigger rate)
  std::int64_t phase_ns = 0;
  std::int64_t budget_ns = 0;  // compute budget; 0 = none stated
  bool triggered = false;      // released by another task's hand-over, not by the clock
};

inline std::int64_t periodNs(double rate_hz) {
  return static_cast<std::int64_t>(std::llround(1e9 / rate_hz));
}

inline std::array<TaskEntry, kTaskCount> taskTable(const TaskRates& rates) {
  const std::int64_t control = periodNs(rates.control_hz);
  return {{
      {TaskId::kControl, "control", 90, control, 0, 1'000'000, false},
      {TaskId::kSafety, "safety", 80, periodNs(rates.safety_hz), 0, 50'000, false},
      {TaskId::kIo, "io", 50, periodNs(rates.io_hz), 0, 0, false},
      {TaskId::kAnomaly, "anomaly", 40, control, control / 2, 10'000'000, true},
      {TaskId::kTelemetry, "telemetry", 10, periodNs(rates.telemetry_hz), 0, 0, false},
  }};
}

}  // namespace vigil::app
