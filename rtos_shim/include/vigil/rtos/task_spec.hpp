#pragma once
// One row of the firmware's task table. The same row drives the lockstep
// scheduler in simulation and a PeriodicTask (a SCHED_FIFO thread) on the
// robot, so the two cannot disagree on periods or priority order.
#include <string>

#include "vigil/rtos/clock.hpp"

namespace vigil::rtos {

struct PeriodicTaskSpec {
  std::string name;
  // Higher runs first at equal release times. On a real-time thread this is
  // the SCHED_FIFO priority: 1..99, or 0 for an ordinary SCHED_OTHER thread.
  int priority = 0;
  TimeNs period_ns = 0;  // > 0
  TimeNs phase_ns = 0;   // first release at start + phase
};

}  // namespace vigil::rtos
