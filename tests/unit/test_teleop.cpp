// Teleop mapping (teleop_twist_joy semantics, joy_node deadzone) and the
// scripted gamepad driving the simulated base through that same mapping.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <vector>

#include "allocation_counter.hpp"
#include "vigil/drivers/joystick.hpp"
#include "vigil/drivers/sim/scripted_gamepad.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/rtos/clock.hpp"

namespace {

using vigil::drivers::BaseCommand;
using vigil::drivers::JoystickState;
using vigil::drivers::TeleopCommand;
using vigil::drivers::TeleopMapping;
using vigil::drivers::sim::Pose2D;
using vigil::drivers::sim::ScriptedGamepad;
using vigil::drivers::sim::ScriptedGamepadParams;
using vigil::drivers::sim::SimSkidSteerBase;
using vigil::drivers::sim::SimSkidSteerParams;
using vigil::rtos::ManualClock;

TeleopMapping padWithTurbo() {
  TeleopMapping m;  // teleop_twist_joy defaults: axes 1/0, scales 0.5, deadman button 0
  m.enable_turbo_button = 5;
  m.scale_linear_turbo = 1.0;
  m.scale_angular_turbo = 1.5;
  m.deadzone = 0.1;
  return m;
}

JoystickState held(float linear, float angular, std::uint32_t buttons = 1U) {
  JoystickState s;
  s.stamp_ns = 42;
  s.connected = true;
  s.axes[1] = linear;
  s.axes[0] = angular;
  s.buttons = buttons;
  return s;
}

TEST(TeleopMapping, DeadzoneIsRescaledWithoutAStep) {
  const TeleopMapping m = padWithTurbo();
  ASSERT_TRUE(m.validate());
  EXPECT_EQ(m.map(held(0.0999F, -0.09F)).linear_mps, 0.0);
  EXPECT_EQ(m.map(held(0.0999F, -0.09F)).angular_radps, 0.0);
  EXPECT_TRUE(m.map(held(0.0F, 0.0F)).enabled);
  EXPECT_NEAR(m.map(held(0.1001F, 0.0F)).linear_mps, 0.0, 1e-4);  // continuous at the edge
  EXPECT_NEAR(m.map(held(0.55F, -0.55F)).linear_mps, 0.5 * 0.5, 1e-6);
  EXPECT_NEAR(m.map(held(0.55F, -0.55F)).angular_radps, -0.5 * 0.5, 1e-6);
  EXPECT_DOUBLE_EQ(m.map(held(1.0F, 1.0F)).linear_mps, 0.5);
  EXPECT_DOUBLE_EQ(m.map(held(-1.0F, 1.0F)).linear_mps, -0.5);
  EXPECT_DOUBLE_EQ(m.map(held(1.7F, 0.0F)).linear_mps, 0.5) << "out-of-range axis not clamped";
  EXPECT_EQ(m.map(held(std::numeric_limits<float>::quiet_NaN(), 0.0F)).linear_mps, 0.0);
  EXPECT_EQ(m.map(held(0.5F, 0.0F)).stamp_ns, 42);
}

TEST(TeleopMapping, TurboSelectsTheTurboScalesButNeverReplacesTheDeadman) {
  const TeleopMapping m = padWithTurbo();
  const TeleopCommand turbo = m.map(held(1.0F, 1.0F, 1U | (1U << 5)));
  EXPECT_TRUE(turbo.enabled);
  EXPECT_DOUBLE_EQ(turbo.linear_mps, 1.0);
  EXPECT_DOUBLE_EQ(turbo.angular_radps, 1.5);
  const TeleopCommand turbo_only = m.map(held(1.0F, 1.0F, 1U << 5));
  EXPECT_FALSE(turbo_only.enabled);
  EXPECT_EQ(turbo_only.linear_mps, 0.0);
  EXPECT_EQ(turbo_only.angular_radps, 0.0);
}

TEST(TeleopMapping, DeadmanReleaseOrDisconnectGivesZeroInTheSameCall) {
  const TeleopMapping m = padWithTurbo();
  JoystickState s = held(1.0F, -1.0F);
  ASSERT_TRUE(m.map(s).enabled);
  s.buttons = 0;  // let go, stick still pushed
  TeleopCommand c = m.map(s);
  EXPECT_FALSE(c.enabled);
  EXPECT_EQ(c.linear_mps, 0.0);
  EXPECT_EQ(c.angular_radps, 0.0);
  s = held(1.0F, -1.0F);
  s.connected = false;  // cable pulled, last report said "deadman held"
  c = m.map(s);
  EXPECT_FALSE(c.enabled);
  EXPECT_EQ(c.linear_mps, 0.0);
  EXPECT_EQ(c.angular_radps, 0.0);
}

TEST(TeleopMapping, ExpressIsTheExactInverseOfMap) {
  for (double deadzone : {0.0, 0.05, 0.2}) {
    TeleopMapping m = padWithTurbo();
    m.deadzone = deadzone;
    for (bool turbo : {false, true}) {
      const double sl = turbo ? m.scale_linear_turbo : m.scale_linear;
      const double sa = turbo ? m.scale_angular_turbo : m.scale_angular;
      for (int i = -20; i <= 20; ++i) {
        for (int j = -20; j <= 20; ++j) {
          const double v = sl * i / 20.0, w = sa * j / 20.0;
          JoystickState s;
          s.connected = true;
          m.express(v, w, turbo, s);
          const TeleopCommand c = m.map(s);
          ASSERT_TRUE(c.enabled);
          ASSERT_NEAR(c.linear_mps, v, 2e-7 * sl) << "dz " << deadzone << " turbo " << turbo;
          ASSERT_NEAR(c.angular_radps, w, 2e-7 * sa) << "dz " << deadzone << " turbo " << turbo;
        }
      }
    }
    JoystickState s;
    s.connected = true;
    m.express(5.0, -5.0, false, s);  // beyond full stick: clamped
    EXPECT_DOUBLE_EQ(m.map(s).linear_mps, m.scale_linear);
    EXPECT_DOUBLE_EQ(m.map(s).angular_radps, -m.scale_angular);
  }
}

TEST(TeleopMapping, ValidateNamesTheBadParameter) {
  TeleopMapping m;
  m.axis_angular = 9;
  EXPECT_FALSE(m.validate());
  m = TeleopMapping{};
  m.enable_button = -1;
  auto r = m.validate();
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("enable_button"), std::string::npos);
  m = TeleopMapping{};
  m.deadzone = 1.0;
  EXPECT_FALSE(m.validate());
  m = TeleopMapping{};
  m.enable_turbo_button = 0;
  EXPECT_FALSE(m.validate());
}

// ---------------------------------------------------------------------------
// Scripted gamepad driving the simulated base (lockstep, 100 Hz physics, the
// pad read and the command sent at 50 Hz as the io task would).

constexpr double kDt = 0.01;
constexpr std::int64_t kDtNs = 10'000'000;

// 20 m: 8 m east, 90 deg left, 4 m north, 90 deg left, 8 m west.
std::vector<Pose2D> uRoute() {
  return {{0, 0, 0}, {4, 0, 0}, {8, 0, 0}, {8, 2, 0}, {8, 4, 0}, {4, 4, 0}, {0, 4, 0}};
}

struct Drive {
  std::vector<Pose2D> trail;
  std::vector<TeleopCommand> commands;
  std::vector<double> times_s;
  bool finished = false;
  double finish_time_s = -1.0;
};

Drive drive(ScriptedGamepad& pad, SimSkidSteerBase& base, ManualClock& clock, const TeleopMapping& mapping,
            double seconds) {
  Drive d;
  const int n = static_cast<int>(seconds / kDt);
  for (int i = 0; i < n; ++i) {
    clock.advance(kDtNs);
    if (i % 2 == 0) {
      pad.update(base.truePose(), clock.now());
      JoystickState js;
      if (pad.latest(js)) {
        const TeleopCommand c = mapping.map(js);
        d.commands.push_back(c);
        d.times_s.push_back(static_cast<double>(clock.now()) * 1e-9);
        base.send(BaseCommand{clock.now(), c.linear_mps, c.angular_radps});
      }
      if (pad.finished() && !d.finished) {
        d.finished = true;
        d.finish_time_s = static_cast<double>(clock.now()) * 1e-9;
      }
    }
    base.step(kDt);
    d.trail.push_back(base.truePose());
  }
  return d;
}

struct TeachRig {
  explicit TeachRig(const ScriptedGamepadParams& gp = {}, TeleopMapping m = TeleopMapping{})
      : mapping(m), base(SimSkidSteerParams{}, clock), pad(uRoute(), mapping, gp) {
    EXPECT_TRUE(base.configure());
    EXPECT_TRUE(base.activate());
    auto c = pad.configure();
    EXPECT_TRUE(c) << c.error().message;
    EXPECT_TRUE(pad.activate());
  }
  ManualClock clock;
  TeleopMapping mapping;
  SimSkidSteerBase base;  // realistic defaults: latency, limits, scale/track errors, noise, slip
  ScriptedGamepad pad;
};

TEST(ScriptedGamepad, DrivesTheRouteThroughTheBaseAndLetsGoAtTheEnd) {
  TeachRig s;
  EXPECT_NEAR(s.pad.routeLengthM(), 20.0, 1e-12);
  const Drive d = drive(s.pad, s.base, s.clock, s.mapping, 200.0);
  ASSERT_TRUE(d.finished) << "progress " << s.pad.progressM() << " m of 20";
  EXPECT_LT(d.finish_time_s, 120.0);
  for (const Pose2D& wp : uRoute()) {
    double closest = 1e9;
    for (const Pose2D& p : d.trail) closest = std::min(closest, std::hypot(p.x_m - wp.x_m, p.y_m - wp.y_m));
    EXPECT_LT(closest, 0.4) << "waypoint (" << wp.x_m << ", " << wp.y_m << ")";
    std::printf("waypoint (%.0f, %.0f): closest %.3f m\n", wp.x_m, wp.y_m, closest);
  }
  std::printf("finished after %.1f s, stopped %.3f m from the last waypoint\n", d.finish_time_s,
              std::hypot(s.base.truePose().x_m, s.base.truePose().y_m - 4.0));
  const Pose2D end = s.base.truePose();
  EXPECT_LT(std::hypot(end.x_m - 0.0, end.y_m - 4.0), 0.4);
  EXPECT_NEAR(std::abs(end.heading_rad), std::numbers::pi, 0.3);
  EXPECT_EQ(s.base.trueLinearMps(), 0.0) << "still moving after the end of the route";

  JoystickState js;
  ASSERT_TRUE(s.pad.latest(js));
  EXPECT_TRUE(js.connected);
  EXPECT_FALSE(vigil::drivers::buttonHeld(js, s.mapping.enable_button)) << "deadman still held at the end";
  EXPECT_FALSE(d.commands.back().enabled);

  // A careful operator: deadman held all the way, 0.25 m/s at most, 0.15 in
  // the corners, never a curve tighter than 0.5 m.
  bool slow_in_corner = false;
  for (std::size_t i = 0; i < d.commands.size(); ++i) {
    const TeleopCommand& c = d.commands[i];
    if (d.times_s[i] < d.finish_time_s) {
      ASSERT_TRUE(c.enabled) << "deadman let go early at " << d.times_s[i];
    }
    EXPECT_LE(c.linear_mps, 0.25 + 1e-6);
    EXPECT_GE(c.linear_mps, 0.0);
    if (c.angular_radps != 0.0) {
      EXPECT_GE(std::abs(c.linear_mps / c.angular_radps), 0.5 - 1e-6);
    }
  }
  for (std::size_t i = 0; i < d.trail.size(); ++i) {
    const Pose2D& p = d.trail[i];
    if (std::hypot(p.x_m - 8.0, p.y_m) < 0.3) slow_in_corner = true;
  }
  EXPECT_TRUE(slow_in_corner);
  for (std::size_t i = 0; i < d.commands.size(); ++i) {
    // Commands sent while the robot was near a corner are at turn speed.
    const auto k = std::min(d.trail.size() - 1, static_cast<std::size_t>(d.times_s[i] / kDt) - 1);
    const Pose2D& p = d.trail[k];
    const bool at_corner = std::hypot(p.x_m - 8.0, p.y_m) < 0.3 || std::hypot(p.x_m - 8.0, p.y_m - 4.0) < 0.3;
    if (at_corner && d.commands[i].enabled) {
      EXPECT_NEAR(d.commands[i].linear_mps, 0.15, 1e-6);
    }
  }
}

TEST(ScriptedGamepad, ReleasingTheDeadmanStopsTheRobot) {
  ScriptedGamepadParams gp;
  gp.release_deadman_at_ns = 10'000'000'000;
  TeachRig s(gp);
  const Drive d = drive(s.pad, s.base, s.clock, s.mapping, 13.0);
  for (std::size_t i = 0; i < d.commands.size(); ++i) {
    if (d.times_s[i] >= 10.0) {
      EXPECT_FALSE(d.commands[i].enabled);
      EXPECT_EQ(d.commands[i].linear_mps, 0.0);
    } else if (d.times_s[i] > 0.1) {
      EXPECT_TRUE(d.commands[i].enabled);
    }
  }
  EXPECT_FALSE(s.pad.finished());
  // Latency 50 ms, then 0.25 m/s at 0.3 m/s^2: stopped well within 3 s.
  EXPECT_EQ(s.base.trueLinearMps(), 0.0);
  EXPECT_GT(s.base.truePose().x_m, 1.5);
}

TEST(ScriptedGamepad, UnpluggingGivesZeroAtOnce) {
  ScriptedGamepadParams gp;
  gp.unplug_at_ns = 8'000'000'000;
  TeachRig s(gp);
  const Drive d = drive(s.pad, s.base, s.clock, s.mapping, 11.0);
  JoystickState js;
  ASSERT_TRUE(s.pad.latest(js));
  EXPECT_FALSE(js.connected);
  for (std::size_t i = 0; i < d.commands.size(); ++i) {
    if (d.times_s[i] >= 8.0) {
      EXPECT_FALSE(d.commands[i].enabled);
    }
  }
  EXPECT_EQ(s.base.trueLinearMps(), 0.0);
}

TEST(ScriptedGamepad, TurboButtonIsHeldWhenAsked) {
  ScriptedGamepadParams gp;
  gp.turbo = true;
  gp.straight_mps = 0.8;  // beyond the normal scale, within the turbo one
  TeleopMapping m;
  m.enable_turbo_button = 4;
  TeachRig s(gp, m);
  s.pad.update(Pose2D{0, 0, 0}, 0);
  JoystickState js;
  ASSERT_TRUE(s.pad.latest(js));
  EXPECT_TRUE(vigil::drivers::buttonHeld(js, 4));
  EXPECT_NEAR(m.map(js).linear_mps, 0.8, 1e-6);
}

TEST(ScriptedGamepad, RefusesABadScript) {
  ScriptedGamepad one({{0, 0, 0}}, TeleopMapping{}, {});
  EXPECT_FALSE(one.configure());
  ScriptedGamepad repeated({{0, 0, 0}, {0, 0, 0}, {1, 0, 0}}, TeleopMapping{}, {});
  EXPECT_FALSE(repeated.configure());
  ScriptedGamepadParams gp;
  gp.turbo = true;  // the default mapping has no turbo button
  ScriptedGamepad turbo(uRoute(), TeleopMapping{}, gp);
  EXPECT_FALSE(turbo.configure());
  ScriptedGamepad ok(uRoute(), TeleopMapping{}, {});
  JoystickState js;
  EXPECT_FALSE(ok.latest(js));
  EXPECT_FALSE(ok.activate());
}

TEST(ScriptedGamepad, UpdateAndMapAllocateNothing) {
  TeachRig s;
  drive(s.pad, s.base, s.clock, s.mapping, 1.0);  // warm-up
  double sink = 0.0;
  const vigil::test::AllocationScope scope;
  for (int i = 0; i < 3000; ++i) {
    s.clock.advance(kDtNs);
    s.pad.update(s.base.truePose(), s.clock.now());
    JoystickState js;
    if (s.pad.latest(js)) {
      const TeleopCommand c = s.mapping.map(js);
      sink += c.linear_mps;
      s.base.send(BaseCommand{s.clock.now(), c.linear_mps, c.angular_radps});
    }
    s.base.step(kDt);
  }
  EXPECT_EQ(scope.count(), 0U);
  EXPECT_GT(sink, 0.0);
}

}  // namespace
