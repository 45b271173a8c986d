// Reference selection and teach-route geometry (paper §3.4; docs/algorithms.md §3-5).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "vigil/dsp/route_model.hpp"

using vigil::dsp::OdometryPose;
using vigil::dsp::ReferencePolicy;
using vigil::dsp::ReferencePose;
using vigil::dsp::ReferenceSelector;
using vigil::dsp::ReferenceSelectorParams;
using vigil::dsp::RouteGeometry;
using vigil::dsp::wrapToPi;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

// Drives a selector along straight / arc / turn-on-the-spot pieces in steps
// of ds (metres) or dtheta (rad, for spinning), returning the references.
class TeachDrive {
 public:
  explicit TeachDrive(ReferenceSelectorParams p) : selector_(p) { feed(); }
  void straight(double length_m, double ds) { arc(length_m, 0.0, ds); }
  void arc(double length_m, double curvature, double ds) {
    const int n = static_cast<int>(std::lround(length_m / ds));
    for (int i = 0; i < n; ++i) {
      const double mid = pose_.heading_rad + 0.5 * curvature * ds;
      pose_.x_m += ds * std::cos(mid);
      pose_.y_m += ds * std::sin(mid);
      pose_.heading_rad = wrapToPi(pose_.heading_rad + curvature * ds);
      feed();
    }
  }
  void spin(double angle_rad, double dtheta) {
    const int n = static_cast<int>(std::lround(std::abs(angle_rad) / dtheta));
    for (int i = 0; i < n; ++i) {
      pose_.heading_rad = wrapToPi(pose_.heading_rad + std::copysign(dtheta, angle_rad));
      feed();
    }
  }
  // End of teaching: the last frame becomes a reference unless it is one.
  void finish() {
    if (refs_.empty() || selector_.current().distance_m > refs_.back().distance_m)
      refs_.push_back(selector_.current());
  }
  const std::vector<ReferencePose>& refs() const { return refs_; }
  const ReferenceSelector& selector() const { return selector_; }

 private:
  void feed() {
    ReferencePose r;
    if (selector_.update(pose_, &r)) refs_.push_back(r);
  }
  ReferenceSelector selector_;
  OdometryPose pose_{};
  std::vector<ReferencePose> refs_;
};

}  // namespace

TEST(WrapToPi, IntoHalfOpenInterval) {
  EXPECT_NEAR(wrapToPi(3.0 * kPi), kPi, 1e-12);
  EXPECT_NEAR(wrapToPi(-kPi), kPi, 1e-12);
  EXPECT_NEAR(wrapToPi(-190.0 * kDeg), 170.0 * kDeg, 1e-12);
  EXPECT_NEAR(wrapToPi(0.1), 0.1, 1e-15);
}

TEST(ReferenceSelector, MaxSeparationKeepsConsecutiveReferencesWithin35cmAnd5Degrees) {
  ReferenceSelectorParams p;  // paper defaults: 0.35 m, 5 deg
  TeachDrive drive(p);
  drive.straight(3.0, 0.0167);
  drive.arc(kPi * 0.8, 1.0 / 0.8, 0.0167);  // 180 deg left, radius 0.8 m
  drive.straight(2.0, 0.0167);
  drive.spin(-kPi / 2.0, 0.5 * kDeg);  // turn on the spot
  drive.straight(1.0, 0.0167);
  const auto& refs = drive.refs();
  ASSERT_GT(refs.size(), 20u);
  EXPECT_DOUBLE_EQ(refs.front().distance_m, 0.0);
  int distance_limited = 0;
  int rotation_limited = 0;
  for (std::size_t i = 1; i < refs.size(); ++i) {
    const double dd = refs[i].distance_m - refs[i - 1].distance_m;
    const double dh = std::abs(wrapToPi(refs[i].heading_rad - refs[i - 1].heading_rad));
    EXPECT_LE(dd, 0.35 + 1e-9) << "reference " << i;
    EXPECT_LE(dh, 5.0 * kDeg + 1e-9) << "reference " << i;
    // Not wastefully dense: one more step (at most 1.67 cm, 1.2 deg on the
    // arc) would have broken a limit.
    const bool by_distance = dd > 0.35 - 0.0167 - 1e-9;
    const bool by_rotation = dh > 5.0 * kDeg - 0.0167 / 0.8 - 1e-9;
    if (by_distance) ++distance_limited;
    if (by_rotation) ++rotation_limited;
    EXPECT_TRUE(by_distance || by_rotation) << "reference " << i << " dd " << dd << " dh " << dh / kDeg;
  }
  EXPECT_GE(distance_limited, 8 + 5 + 2);  // the straights
  EXPECT_GE(rotation_limited, 36 + 17);    // the arc and the spin, ~5 deg each
  EXPECT_NEAR(drive.selector().distance_m(), 3.0 + 0.8 * kPi + 2.0 + 1.0, 0.02);
}

TEST(ReferenceSelector, FixedSpacingEvery7cmOnAverage) {
  ReferenceSelectorParams p;
  p.policy = ReferencePolicy::kFixedSpacing;
  p.fixed_spacing_m = 0.07;
  TeachDrive drive(p);
  drive.straight(7.0, 0.0167);  // steps that do not divide 7 cm
  const auto& refs = drive.refs();
  // One reference at the start and one per 7 cm after it.
  EXPECT_NEAR(static_cast<double>(refs.size()), 101.0, 1.0);
  for (std::size_t i = 1; i < refs.size(); ++i) {
    const double dd = refs[i].distance_m - refs[i - 1].distance_m;
    EXPECT_GT(dd, 0.07 - 0.0167 - 1e-9);
    EXPECT_LT(dd, 0.07 + 0.0167 + 1e-9);
  }
  const double mean_spacing = refs.back().distance_m / static_cast<double>(refs.size() - 1);
  EXPECT_NEAR(mean_spacing, 0.07, 0.002);
}

TEST(ReferenceSelector, ResetStartsANewRoute) {
  ReferenceSelector s;
  ReferencePose r;
  EXPECT_TRUE(s.update({1.0, 2.0, 0.5}, &r));
  EXPECT_DOUBLE_EQ(r.distance_m, 0.0);
  EXPECT_DOUBLE_EQ(r.heading_rad, 0.5);
  EXPECT_FALSE(s.update({1.1, 2.0, 0.5}));
  EXPECT_NEAR(s.distance_m(), 0.1, 1e-12);
  EXPECT_NEAR(s.current().distance_m, 0.1, 1e-12);
  EXPECT_DOUBLE_EQ(s.current().x_m, 1.1);
  s.reset();
  EXPECT_EQ(s.referencesTaken(), 0);
  EXPECT_TRUE(s.update({5.0, 5.0, 0.0}));
  EXPECT_DOUBLE_EQ(s.distance_m(), 0.0);
}

TEST(RouteGeometry, RejectsBadInput) {
  EXPECT_FALSE(RouteGeometry::create({}).hasValue());
  const std::vector<ReferencePose> backwards = {{0.0, 0, 0, 0}, {0.5, 0, 0, 0}, {0.4, 0, 0, 0}};
  const auto g = RouteGeometry::create(backwards);
  ASSERT_FALSE(g.hasValue());
  EXPECT_NE(g.error().message.find("reference 2"), std::string::npos);
  EXPECT_THROW(RouteGeometry{backwards}, std::invalid_argument);
  const std::vector<ReferencePose> nan = {{0.0, 0, 0, std::nan("")}};
  EXPECT_FALSE(RouteGeometry::create(nan).hasValue());
}

TEST(RouteGeometry, BracketAndInterpolatedHeadingAcrossTheWrap) {
  // Headings 170, 178, -176 (= 184), -170 (= 190) deg: unwrapping must make
  // the heading continuous through 180 deg.
  const std::vector<ReferencePose> refs = {{0.0, 0, 0, 170.0 * kDeg},
                                           {0.3, 0, 0, 178.0 * kDeg},
                                           {0.6, 0, 0, -176.0 * kDeg},
                                           {1.0, 0, 0, -170.0 * kDeg}};
  const RouteGeometry g(refs);
  EXPECT_DOUBLE_EQ(g.length_m(), 1.0);
  EXPECT_EQ(g.referenceCount(), 4);
  const auto b = g.bracket(0.45);
  EXPECT_EQ(b.behind, 1);
  EXPECT_EQ(b.front, 2);
  EXPECT_NEAR(b.fraction, 0.5, 1e-12);
  EXPECT_NEAR(g.headingAt(0.45), 181.0 * kDeg, 1e-12);
  EXPECT_NEAR(g.headingChange(0.0, 1.0), 20.0 * kDeg, 1e-12);
  EXPECT_NEAR(g.headingChange(1.0, 0.0), -20.0 * kDeg, 1e-12);
  EXPECT_NEAR(g.headingAt(0.8), 187.0 * kDeg, 1e-12);
  // Exactly on a reference: it is the one behind, fraction 0.
  const auto on = g.bracket(0.3);
  EXPECT_EQ(on.behind, 1);
  EXPECT_EQ(on.front, 2);
  EXPECT_DOUBLE_EQ(on.fraction, 0.0);
  // Beyond the ends: clamped, constant heading.
  EXPECT_EQ(g.bracket(-1.0).behind, 0);
  EXPECT_EQ(g.bracket(-1.0).front, 0);
  EXPECT_EQ(g.bracket(5.0).behind, 3);
  EXPECT_EQ(g.bracket(5.0).front, 3);
  EXPECT_NEAR(g.headingAt(5.0), 190.0 * kDeg, 1e-12);
  EXPECT_EQ(g.nearestReference(0.44), 1);
  EXPECT_EQ(g.nearestReference(0.46), 2);
}

TEST(RouteGeometry, TurnOnTheSpotIsAHeadingStepAtOneDistance) {
  const std::vector<ReferencePose> refs = {{0.0, 0, 0, 0.0},
                                           {0.5, 0, 0, 0.0},
                                           {0.5, 0, 0, -45.0 * kDeg},
                                           {0.5, 0, 0, -90.0 * kDeg},
                                           {1.0, 0, 0, -90.0 * kDeg}};
  const RouteGeometry g(refs);
  const auto b = g.bracket(0.5);
  EXPECT_EQ(b.behind, 3);  // the last of the references at 0.5 m
  EXPECT_EQ(b.front, 4);
  EXPECT_NEAR(g.headingAt(0.499), 0.0, 1e-12);  // reference 1 (0.5 m, 0 deg) is in front
  EXPECT_NEAR(g.headingAt(0.5), -90.0 * kDeg, 1e-12);
  EXPECT_NEAR(g.headingChange(0.2, 0.8), -90.0 * kDeg, 1e-12);
  EXPECT_TRUE(g.isTightTurnAhead(0.3));
  EXPECT_FALSE(g.isTightTurnAhead(0.6));
  // Finite turn rate: the 90 deg step spread over the 0.2 m central difference.
  EXPECT_NEAR(g.turnRateAt(0.5), -90.0 * kDeg / 0.2, 1e-9);
}

TEST(RouteGeometry, TurnRateOnAnArcIsTheCurvature) {
  ReferenceSelectorParams p;
  TeachDrive drive(p);
  drive.straight(2.0, 0.01);
  drive.arc(kPi, 1.0, 0.01);  // 180 deg left, radius 1 m
  drive.straight(2.0, 0.01);
  drive.finish();
  const RouteGeometry g(drive.refs());
  EXPECT_NEAR(g.length_m(), 4.0 + kPi, 0.01);
  EXPECT_NEAR(g.turnRateAt(1.0), 0.0, 1e-9);
  EXPECT_NEAR(g.turnRateAt(2.0 + kPi / 2.0), 1.0, 0.02);
  EXPECT_NEAR(g.turnRateAt(5.8), 0.0, 1e-9);
  EXPECT_NEAR(g.headingChange(0.0, g.end_m()), kPi, 0.01);
  // The taught heading changes by more than 20 deg over the next 0.5 m when
  // more than 0.349 m of the arc is within it.
  EXPECT_FALSE(g.isTightTurnAhead(1.0));
  EXPECT_FALSE(g.isTightTurnAhead(2.0 - 0.5 + 0.30));  // 0.30 m of arc ahead: 17 deg
  EXPECT_TRUE(g.isTightTurnAhead(2.0 - 0.5 + 0.40));   // 0.40 m of arc ahead: 23 deg
  EXPECT_TRUE(g.isTightTurnAhead(3.0));
  EXPECT_FALSE(g.isTightTurnAhead(2.0 + kPi - 0.30));  // 0.30 m of arc left
  EXPECT_FALSE(g.isTightTurnAhead(6.0));
  // Against a 30 deg threshold the arc's 28.6 deg per 0.5 m is not tight.
  EXPECT_FALSE(g.isTightTurnAhead(3.0, 0.5, 30.0));
}
