// The mission state machine: every transition of docs/architecture.md, the
// refusals, and that SAFE_STOP is left only by a button once the cause is gone.
#include <gtest/gtest.h>

#include <string>

#include "vigil/app/mission.hpp"

namespace {

using vigil::app::MissionDetail;
using vigil::app::MissionInput;
using vigil::app::MissionState;
using vigil::app::MissionStateMachine;

TEST(Mission, TeachThenPatrolThenEndOfRoute) {
  MissionStateMachine m;
  EXPECT_EQ(m.state(), MissionState::kIdle);
  auto t = m.handle(MissionInput::kTeachButton, 10, false);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->from, MissionState::kIdle);
  EXPECT_EQ(t->to, MissionState::kTeach);
  EXPECT_EQ(t->stamp_ns, 10);
  // The second press does not leave TEACH by itself: the route must be saved first.
  EXPECT_FALSE(m.handle(MissionInput::kTeachButton, 20, false));
  EXPECT_EQ(m.state(), MissionState::kTeach);
  t = m.handle(MissionInput::kRouteSaved, 30, true, MissionDetail::of("42 references"));
  ASSERT_TRUE(t);
  EXPECT_EQ(t->to, MissionState::kIdle);
  EXPECT_EQ(t->detail.view(), "42 references");
  EXPECT_TRUE(m.handle(MissionInput::kPatrolButton, 40, true));
  EXPECT_EQ(m.state(), MissionState::kPatrol);
  EXPECT_FALSE(m.handle(MissionInput::kTeachButton, 45, true)) << "no teaching while patrolling";
  t = m.handle(MissionInput::kEndOfRoute, 50, true);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->to, MissionState::kIdle);
}

TEST(Mission, PatrolRefusesWithoutAValidRouteAndSaysWhy) {
  MissionStateMachine m;
  EXPECT_FALSE(m.handle(MissionInput::kPatrolButton, 1, false, MissionDetail::of("route.vgr: bad checksum")));
  EXPECT_EQ(m.state(), MissionState::kIdle);
  EXPECT_EQ(m.refused(), "route.vgr: bad checksum");
  EXPECT_FALSE(m.handle(MissionInput::kPatrolButton, 2, false));
  EXPECT_EQ(m.refused(), "no valid route");
  EXPECT_TRUE(m.handle(MissionInput::kPatrolButton, 3, true));
  EXPECT_TRUE(m.refused().empty());
}

TEST(Mission, AlarmAndReset) {
  MissionStateMachine m;
  m.handle(MissionInput::kPatrolButton, 0, true);
  auto t = m.handle(MissionInput::kAnomalyAlarm, 5, true, MissionDetail::of("track 3 at 12.4 m"));
  ASSERT_TRUE(t);
  EXPECT_EQ(t->to, MissionState::kAlarm);
  EXPECT_FALSE(m.handle(MissionInput::kAnomalyAlarm, 6, true)) << "one alarm state, not stacked";
  t = m.handle(MissionInput::kResetButton, 7, true);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->to, MissionState::kPatrol);
  // End of route during an alarm ends the patrol as well.
  m.handle(MissionInput::kAnomalyAlarm, 8, true);
  EXPECT_EQ(m.handle(MissionInput::kEndOfRoute, 9, true)->to, MissionState::kIdle);
}

TEST(Mission, LoopPatrolRestartsAtTheEnd) {
  MissionStateMachine m({.loop_patrol = true, .hold_in_alarm = false});
  m.handle(MissionInput::kPatrolButton, 0, true);
  auto t = m.handle(MissionInput::kEndOfRoute, 1, true);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->from, MissionState::kPatrol);
  EXPECT_EQ(t->to, MissionState::kPatrol);
}

// A state machine brought into `start` by its own inputs.
MissionStateMachine machineIn(MissionState start) {
  MissionStateMachine m;
  if (start == MissionState::kTeach) m.handle(MissionInput::kTeachButton, 0, false);
  if (start == MissionState::kPatrol || start == MissionState::kAlarm)
    m.handle(MissionInput::kPatrolButton, 0, true);
  if (start == MissionState::kAlarm) m.handle(MissionInput::kAnomalyAlarm, 0, true);
  return m;
}

TEST(Mission, FaultStopsFromAnyStateAndNeedsAButtonAfterItClears) {
  for (MissionState start :
       {MissionState::kIdle, MissionState::kTeach, MissionState::kPatrol, MissionState::kAlarm}) {
    MissionStateMachine m = machineIn(start);
    ASSERT_EQ(m.state(), start);
    auto t = m.handle(MissionInput::kFault, 10, true, MissionDetail::of("camera silent 212 ms"));
    ASSERT_TRUE(t);
    EXPECT_EQ(t->from, start);
    EXPECT_EQ(t->to, MissionState::kSafeStop);
    EXPECT_EQ(t->detail.view(), "camera silent 212 ms");
    EXPECT_FALSE(m.handle(MissionInput::kFault, 11, true)) << "a second fault is no new transition";
    // Buttons do nothing while the cause persists.
    EXPECT_FALSE(m.handle(MissionInput::kResetButton, 12, true));
    EXPECT_FALSE(m.handle(MissionInput::kPatrolButton, 13, true));
    EXPECT_EQ(m.state(), MissionState::kSafeStop);
    // The cause going away alone does not move the robot again.
    EXPECT_FALSE(m.handle(MissionInput::kFaultCleared, 14, true));
    EXPECT_EQ(m.state(), MissionState::kSafeStop);
    t = m.handle(MissionInput::kResetButton, 15, true);
    ASSERT_TRUE(t);
    EXPECT_EQ(t->to, MissionState::kIdle) << "reset leaves SAFE_STOP to IDLE";
  }
}

TEST(Mission, PatrolButtonResumesOnlyAnInterruptedPatrol) {
  for (MissionState start :
       {MissionState::kIdle, MissionState::kTeach, MissionState::kPatrol, MissionState::kAlarm}) {
    MissionStateMachine m = machineIn(start);
    m.handle(MissionInput::kFault, 10, true, MissionDetail::of("localisation lost"));
    EXPECT_EQ(m.interrupted(), start);
    m.handle(MissionInput::kFaultCleared, 11, true);
    const auto t = m.handle(MissionInput::kPatrolButton, 12, true);
    ASSERT_TRUE(t);
    const bool was_patrolling = start == MissionState::kPatrol || start == MissionState::kAlarm;
    EXPECT_EQ(t->to, was_patrolling ? MissionState::kPatrol : MissionState::kIdle)
        << "from " << vigil::app::toString(start);
  }
  // Without a valid route there is nothing to resume.
  MissionStateMachine m;
  m.handle(MissionInput::kPatrolButton, 0, true);
  m.handle(MissionInput::kFault, 10, true);
  m.handle(MissionInput::kFaultCleared, 11, true);
  const auto t = m.handle(MissionInput::kPatrolButton, 12, false);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->to, MissionState::kIdle);
}

TEST(Mission, DetailIsTruncatedNotOverflowed) {
  const std::string long_text(500, 'x');
  const auto d = MissionDetail::of(long_text);
  EXPECT_EQ(d.view().size(), d.text.size() - 1);
  EXPECT_EQ(vigil::app::toString(MissionState::kSafeStop), "SAFE_STOP");
  EXPECT_EQ(vigil::app::toString(MissionInput::kEndOfRoute), "end of route");
}

}  // namespace
