#include <gtest/gtest.h>

#include "vigil/rtos/clock.hpp"

using vigil::rtos::ManualClock;
using vigil::rtos::MonotonicClock;

TEST(ManualClock, SleepUntilJumpsForwardNeverBack) {
  ManualClock clock(100);
  clock.sleepUntil(250);
  EXPECT_EQ(clock.now(), 250);
  clock.sleepUntil(200);
  EXPECT_EQ(clock.now(), 250);
  clock.advance(10);
  EXPECT_EQ(clock.now(), 260);
}

TEST(MonotonicClock, SleepsUntilAbsoluteDeadline) {
  MonotonicClock clock;
  const auto start = clock.now();
  clock.sleepUntil(start + 2 * vigil::rtos::kNsPerMs);
  EXPECT_GE(clock.now(), start + 2 * vigil::rtos::kNsPerMs);
}
