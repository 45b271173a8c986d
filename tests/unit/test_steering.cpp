// Steering law (paper §3.6, eq. 4; docs/algorithms.md §5).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "vigil/dsp/route_model.hpp"
#include "vigil/dsp/steering.hpp"

using vigil::dsp::ReferencePose;
using vigil::dsp::RouteGeometry;
using vigil::dsp::SteeringController;
using vigil::dsp::steeringLaw;
using vigil::dsp::SteeringParams;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

// 3 m straight, a 90 deg left turn of radius 1 m (3 .. 4.571 m), 3 m straight;
// references every 5 cm with the exact teach heading.
RouteGeometry lTurnRoute() {
  std::vector<ReferencePose> refs;
  const double arc = kPi / 2.0;
  for (int i = 0; i <= 152; ++i) {
    const double d = 0.05 * i;
    const double heading = d < 3.0 ? 0.0 : (d < 3.0 + arc ? d - 3.0 : kPi / 2.0);
    refs.push_back({d, 0.0, 0.0, heading});
  }
  // The arc's end falls between references: add it exactly.
  refs.push_back({3.0 + arc, 0.0, 0.0, kPi / 2.0});
  std::sort(refs.begin(), refs.end(),
            [](const ReferencePose& a, const ReferencePose& b) { return a.distance_m < b.distance_m; });
  return RouteGeometry(refs);
}

}  // namespace

TEST(Steering, TurnedLeftSteersRight) {
  SteeringParams p;  // kappa 3 /s, omega_max 0.6 rad/s
  // theta_delta > 0: turned left (counter-clockwise) of the reference.
  const auto c = steeringLaw(p, 5.0 * kDeg, 0.25, 0.0);
  EXPECT_LT(c.angular_radps, 0.0);
  EXPECT_NEAR(c.angular_radps, -3.0 * 5.0 * kDeg, 1e-12);
  EXPECT_FALSE(c.saturated);
  const auto r = steeringLaw(p, -5.0 * kDeg, 0.25, 0.0);
  EXPECT_NEAR(r.angular_radps, 3.0 * 5.0 * kDeg, 1e-12);
  EXPECT_DOUBLE_EQ(steeringLaw(p, 0.0, 0.25, 0.0).angular_radps, 0.0);
}

TEST(Steering, SaturatesAtOmegaMax) {
  SteeringParams p;
  const auto c = steeringLaw(p, 30.0 * kDeg, 0.25, 0.0);  // -1.57 rad/s unsaturated
  EXPECT_TRUE(c.saturated);
  EXPECT_DOUBLE_EQ(c.angular_radps, -0.6);
  const auto d = steeringLaw(p, -30.0 * kDeg, 0.25, 0.0);
  EXPECT_DOUBLE_EQ(d.angular_radps, 0.6);
  // Just inside the limit: 0.2 rad * 3 /s = 0.6 - epsilon.
  const auto e = steeringLaw(p, -0.1999, 0.25, 0.0);
  EXPECT_FALSE(e.saturated);
  EXPECT_NEAR(e.angular_radps, 0.5997, 1e-12);
  // The feed-forward counts towards the limit too.
  const auto f = steeringLaw(p, -0.15, 0.15, 1.0);  // 0.45 + 0.15
  EXPECT_NEAR(f.angular_radps, 0.6, 1e-12);
  const auto g = steeringLaw(p, -0.16, 0.15, 1.0);
  EXPECT_TRUE(g.saturated);
  EXPECT_DOUBLE_EQ(g.angular_radps, 0.6);
}

TEST(Steering, FeedForwardTurnsAtTheTeachRate) {
  const RouteGeometry route = lTurnRoute();
  SteeringController ctl;
  // On the arc, aligned (theta_delta = 0): omega = v * 1 rad/m.
  const auto c = ctl.compute(route, 3.8, 0.0);
  EXPECT_TRUE(c.tight_turn);
  EXPECT_DOUBLE_EQ(c.linear_mps, 0.15);
  EXPECT_NEAR(c.angular_radps, 0.15 * 1.0, 1e-9);
  // With an error the proportional term adds to it.
  const auto d = ctl.compute(route, 3.8, 2.0 * kDeg);
  EXPECT_NEAR(d.angular_radps, 0.15 - 3.0 * 2.0 * kDeg, 1e-9);
  SteeringParams no_ff;
  no_ff.feed_forward = false;
  EXPECT_NEAR(SteeringController(no_ff).compute(route, 3.8, 0.0).angular_radps, 0.0, 1e-12);
}

TEST(Steering, SpeedScheduleSlowsForTightTurns) {
  const RouteGeometry route = lTurnRoute();
  SteeringController ctl;
  struct Point {
    double d_m;
    double v_mps;
  };
  // Tight while more than 20 deg (0.349 m of the 1 m radius arc) of turning
  // lies within the next 0.5 m.
  const Point points[] = {{0.5, 0.25}, {2.7, 0.25}, {2.8, 0.25},  {2.9, 0.15}, {3.0, 0.15},
                          {3.8, 0.15}, {4.2, 0.15}, {4.45, 0.25}, {5.0, 0.25}, {7.0, 0.25}};
  for (const Point& pt : points) {
    const auto c = ctl.compute(route, pt.d_m, 0.0);
    EXPECT_DOUBLE_EQ(c.linear_mps, pt.v_mps) << "at " << pt.d_m << " m";
    EXPECT_EQ(c.tight_turn, pt.v_mps < 0.2) << "at " << pt.d_m << " m";
  }
  // On the straights there is no feed-forward.
  EXPECT_NEAR(ctl.compute(route, 1.0, 0.0).angular_radps, 0.0, 1e-12);
  EXPECT_NEAR(ctl.compute(route, 6.0, 0.0).angular_radps, 0.0, 1e-12);
}
