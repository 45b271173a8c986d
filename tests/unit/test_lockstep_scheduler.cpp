// The lockstep scheduler: release times, priority order at equal times,
// clock advance, stop.
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "vigil/rtos/lockstep_scheduler.hpp"

namespace {

using vigil::rtos::kNsPerMs;
using vigil::rtos::LockstepScheduler;
using vigil::rtos::ManualClock;
using vigil::rtos::TimeNs;

struct Release {
  std::string task;
  TimeNs at;
  TimeNs clock;
};

TEST(LockstepScheduler, ReleasesInTimeThenPriorityOrder) {
  ManualClock clock(1000 * kNsPerMs);
  LockstepScheduler s(clock);
  std::vector<Release> log;
  auto body = [&](const char* name) {
    return [&log, &clock, name](TimeNs at) { log.push_back({name, at, clock.now()}); };
  };
  // Added low priority first: priority, not insertion, decides at equal times.
  s.add({"telemetry", 1, 100 * kNsPerMs, 0}, body("telemetry"));
  s.add({"safety", 5, 20 * kNsPerMs, 0}, body("safety"));
  s.add({"control", 9, 50 * kNsPerMs, 0}, body("control"));
  s.runUntil(1100 * kNsPerMs);
  ASSERT_FALSE(log.empty());
  for (const auto& r : log) EXPECT_EQ(r.at, r.clock) << r.task;  // the clock shows the release time
  // t = 1000: control, safety, telemetry.
  ASSERT_GE(log.size(), 3u);
  EXPECT_EQ(log[0].task, "control");
  EXPECT_EQ(log[1].task, "safety");
  EXPECT_EQ(log[2].task, "telemetry");
  for (std::size_t i = 1; i < log.size(); ++i) EXPECT_LE(log[i - 1].at, log[i].at);
  // Inclusive of until: safety at 1000..1100 step 20 = 6, control 1000, 1050, 1100 = 3, telemetry 2.
  EXPECT_EQ(s.stats(1).releases, 6u);
  EXPECT_EQ(s.stats(2).releases, 3u);
  EXPECT_EQ(s.stats(0).releases, 2u);
  EXPECT_EQ(clock.now(), 1100 * kNsPerMs);
  // Continuing picks up exactly where it left off (no release lost or repeated).
  log.clear();
  s.runUntil(1140 * kNsPerMs);
  ASSERT_EQ(log.size(), 2u);
  EXPECT_EQ(log[0].at, 1120 * kNsPerMs);
  EXPECT_EQ(log[1].at, 1140 * kNsPerMs);
}

TEST(LockstepScheduler, PhaseDelaysTheFirstRelease) {
  ManualClock clock;
  LockstepScheduler s(clock);
  std::vector<TimeNs> at;
  s.add({"io", 0, 10 * kNsPerMs, 3 * kNsPerMs}, [&](TimeNs t) { at.push_back(t); });
  s.runUntil(25 * kNsPerMs);
  EXPECT_EQ(at, (std::vector<TimeNs>{3 * kNsPerMs, 13 * kNsPerMs, 23 * kNsPerMs}));
  EXPECT_EQ(clock.now(), 25 * kNsPerMs);
}

TEST(LockstepScheduler, StopLeavesTheClockAtTheStoppingRelease) {
  ManualClock clock;
  LockstepScheduler s(clock);
  int n = 0;
  s.add({"control", 0, 10 * kNsPerMs, 0}, [&](TimeNs) {
    if (++n == 4) s.requestStop();
  });
  s.runUntil(1000 * kNsPerMs);
  EXPECT_EQ(n, 4);
  EXPECT_TRUE(s.stopRequested());
  EXPECT_EQ(clock.now(), 30 * kNsPerMs);
}

TEST(LockstepScheduler, RejectsBadTasks) {
  ManualClock clock;
  LockstepScheduler s(clock);
  EXPECT_THROW(s.add({"x", 0, 0, 0}, [](TimeNs) {}), std::invalid_argument);
  EXPECT_THROW(s.add({"y", 0, 10, 0}, nullptr), std::invalid_argument);
}

TEST(LockstepScheduler, ABodyThatOverrunsSkipsItsMissedReleases) {
  ManualClock clock(0);
  LockstepScheduler scheduler(clock);
  std::vector<TimeNs> releases;
  const std::size_t task = scheduler.add({"slow", 1, 10, 0}, [&](TimeNs release) {
    releases.push_back(release);
    if (release == 20) clock.advance(25);  // ends at 45: misses 30 and 40
  });
  scheduler.runUntil(70);
  EXPECT_EQ(releases, (std::vector<TimeNs>{0, 10, 20, 50, 60, 70}));
  EXPECT_EQ(scheduler.stats(task).missed_releases, 2U);
}

}  // namespace
