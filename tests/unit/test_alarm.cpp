// Track -> alarm logic (app/alarm.hpp), the alarm snapshot, and the azimuth
// alignment helpers the anomaly task uses (dsp/anomaly_detector.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include <opencv2/core.hpp>

#include "vigil/app/alarm.hpp"
#include "vigil/app/alarm_snapshot.hpp"
#include "vigil/dsp/anomaly_detector.hpp"

namespace vigil::app {
namespace {

const dsp::PanoramaSpec kSpec{720, 128, 25.0, -45.0};

// The bearing rule alone (no pose, no candidate time, no settling): what the
// firmware falls back to without odometry.
AlarmParams bearingOnly() {
  AlarmParams p;
  p.alarm_after_s = 0.0;
  p.settle_m = 0.0;
  return p;
}

TrackObservation seen(double t_s, double route_m, float x_px, bool confirmed = true) {
  TrackObservation o;
  o.stamp_ns = static_cast<std::int64_t>(t_s * 1e9);
  o.route_distance_m = route_m;
  o.estimate.x_px = x_px;
  o.estimate.y_px = 64.0f;
  o.estimate.weight_share = 0.8f;
  o.estimate.anomaly_pixels = 200;
  o.confirmed = confirmed;
  o.passing = confirmed;
  return o;
}

// The logic with the pass started at 0 m for the first two filters.
AlarmLogic twoFiltersStarted() {
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false), 0);
  logic.update(seen(0.0, 0.0, 0.0f, false), 1);
  return logic;
}

TEST(AlarmLogic, OneAlarmPerFollowedObject) {
  AlarmLogic logic(bearingOnly(), kSpec, "dense");
  EXPECT_FALSE(logic.update(seen(0.0, 1.0, 100.0f, false)));
  auto first = logic.update(seen(0.1, 1.0, 100.0f));
  ASSERT_TRUE(first);
  EXPECT_EQ(first->id, 1u);
  EXPECT_EQ(first->methodName(), "dense");
  EXPECT_NEAR(first->azimuth_deg, 50.0, 1e-9);  // 360 * 100 / 720
  EXPECT_NEAR(first->elevation_deg, kSpec.elevationDeg(64.0), 1e-9);
  // Followed while it drifts in azimuth (the robot passing it): no new alarm.
  for (int i = 1; i < 60; ++i)
    EXPECT_FALSE(logic.update(seen(0.1 + i * 0.07, 1.0 + i * 0.03, 100.0f + static_cast<float>(i) * 4.0f)));
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, ReacquiredNearWhereItWasLostIsTheSameObject) {
  AlarmLogic logic(bearingOnly(), kSpec, "robust");
  ASSERT_TRUE(logic.update(seen(0.0, 2.0, 300.0f)));
  EXPECT_FALSE(logic.update(seen(0.5, 2.2, 310.0f, false)));  // lost
  EXPECT_FALSE(logic.update(seen(1.5, 2.8, 330.0f)));         // back, 15 deg on, 0.6 m on
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, ADifferentBearingOrPlaceIsANewObject) {
  AlarmLogic logic(bearingOnly(), kSpec, "dense");
  ASSERT_TRUE(logic.update(seen(0.0, 2.0, 100.0f)));
  EXPECT_FALSE(logic.update(seen(0.2, 2.0, 100.0f, false)));
  // Same place on the route, opposite side of the robot.
  auto second = logic.update(seen(0.4, 2.1, 460.0f));
  ASSERT_TRUE(second);
  EXPECT_EQ(second->id, 2u);
  EXPECT_FALSE(logic.update(seen(0.5, 2.1, 460.0f, false)));
  // Same bearing as the first, but 10 m further along the route, a minute on.
  EXPECT_TRUE(logic.update(seen(60.0, 12.0, 100.0f)));
  EXPECT_EQ(logic.alarmsRaised(), 3u);
}

TEST(AlarmLogic, AWalkerFoundAgainSoonAfterIsTheSameObject) {
  AlarmLogic logic(bearingOnly(), kSpec, "dense");
  ASSERT_TRUE(logic.update(seen(217.8, 20.2, 44.0f)));
  EXPECT_FALSE(logic.update(seen(218.5, 20.5, 60.0f, false)));
  // 26 s and 6 m later, 30 deg on from where it was last seen.
  EXPECT_FALSE(logic.update(seen(244.9, 26.6, 90.0f)));
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, AJumpWhileConfirmedIsJudgedAfresh) {
  AlarmLogic logic(bearingOnly(), kSpec, "dense");
  ASSERT_TRUE(logic.update(seen(0.0, 2.0, 100.0f)));
  // The filter moves to another blob 90 deg away without losing the track.
  EXPECT_TRUE(logic.update(seen(0.07, 2.0, 280.0f)));
  // ... and back to the first: that one was alarmed already.
  EXPECT_FALSE(logic.update(seen(0.14, 2.0, 102.0f)));
  EXPECT_EQ(logic.alarmsRaised(), 2u);
}

TEST(AlarmLogic, FailingFramesOfAConfirmedTrackAreIgnored) {
  AlarmLogic logic(bearingOnly(), kSpec, "dense");
  ASSERT_TRUE(logic.update(seen(0.0, 2.0, 100.0f)));
  TrackObservation noise = seen(0.07, 2.0, 500.0f);
  noise.passing = false;  // still confirmed (hysteresis), estimate elsewhere
  EXPECT_FALSE(logic.update(noise));
  EXPECT_FALSE(logic.update(seen(0.14, 2.0, 104.0f)));
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, AzimuthWrapsAtStraightAhead) {
  AlarmLogic logic(bearingOnly(), kSpec, "dense");
  ASSERT_TRUE(logic.update(seen(0.0, 2.0, 715.0f)));  // 357.5 deg
  EXPECT_FALSE(logic.update(seen(0.2, 2.0, 5.0f, false)));
  EXPECT_FALSE(logic.update(seen(0.4, 2.0, 5.0f)));  // 2.5 deg: 5 deg away across the seam
  EXPECT_EQ(logic.alarmsRaised(), 1u);
  EXPECT_NEAR(azimuthDifferenceDeg(2.5, 357.5), 5.0, 1e-12);
  EXPECT_NEAR(azimuthDifferenceDeg(357.5, 2.5), -5.0, 1e-12);
}

TEST(AlarmLogic, ANewPassAlarmsAgain) {
  AlarmLogic logic(bearingOnly(), kSpec, "dense");
  ASSERT_TRUE(logic.update(seen(0.0, 2.0, 100.0f)));
  logic.newPass();
  EXPECT_EQ(logic.objectsRemembered(), 0);
  EXPECT_TRUE(logic.update(seen(60.0, 2.0, 100.0f)));
}

TEST(AlarmLogic, MemoryFullForgetsTheOldest) {
  AlarmLogic logic(bearingOnly(), kSpec, "dense");
  for (int i = 0; i < 70; ++i) {
    ASSERT_TRUE(logic.update(seen(60.0 * i, 10.0 * i, 100.0f))) << i;
    logic.update(seen(60.0 * i + 0.5, 10.0 * i, 100.0f, false));
  }
  EXPECT_EQ(logic.objectsRemembered(), 64);
  EXPECT_EQ(logic.alarmsRaised(), 70u);
}

// A sighting placed in the world (what the firmware adds from odometry).
// The robot drives along the x axis, at x = route_m.
TrackObservation placed(double t_s, double route_m, float x_px, double x_m, double y_m,
                        double range_m = 4.0) {
  TrackObservation o = seen(t_s, route_m, x_px);
  o.has_position = true;
  o.x_m = x_m;
  o.y_m = y_m;
  o.range_m = range_m;
  o.bearing_rad = std::atan2(y_m, x_m - route_m);
  return o;
}

TEST(AlarmLogic, ACandidateAlarmsOnlyAfterBeingFollowedLongEnough) {
  AlarmLogic logic({}, kSpec, "robust");      // alarm_after_s 0.5, settle_m 2
  logic.update(seen(0.0, 0.0, 0.0f, false));  // the pass started at 0 m
  EXPECT_FALSE(logic.update(placed(0.1, 2.0, 100.0f, 5.0, 3.0)));
  EXPECT_FALSE(logic.update(placed(0.3, 2.1, 101.0f, 5.0, 3.0)));
  EXPECT_FALSE(logic.update(seen(0.4, 2.1, 101.0f, false)));  // lost at 0.4 s: a flicker, no alarm
  EXPECT_EQ(logic.alarmsRaised(), 0u);
  EXPECT_FALSE(logic.update(placed(1.0, 2.3, 101.0f, 5.0, 3.0)));  // again, from the start
  EXPECT_FALSE(logic.update(placed(1.4, 2.4, 102.0f, 5.02, 3.01)));
  auto alarm = logic.update(placed(1.5, 2.5, 102.0f, 5.01, 2.99));
  ASSERT_TRUE(alarm);
  EXPECT_EQ(alarm->id, 1u);
}

TEST(AlarmLogic, NoAlarmBeforeTheRobotHasSettledOnTheRoute) {
  AlarmLogic logic({}, kSpec, "robust");
  for (int i = 0; i <= 20; ++i)  // 0.0 .. 1.9 m along the route in 2 s (settle_m 2)
    EXPECT_FALSE(logic.update(placed(0.1 * i, 0.095 * i, 100.0f, 3.0, 1.0)));
  // Beyond settle_m the same blob becomes a candidate and alarms 0.5 s on.
  bool alarmed = false;
  for (int i = 0; i <= 10 && !alarmed; ++i)
    alarmed = logic.update(placed(2.1 + 0.1 * i, 2.0 + 0.05 * i, 100.0f, 3.0, 1.0)).has_value();
  EXPECT_TRUE(alarmed);
}

constexpr double kUnknownHeight = std::numeric_limits<double>::quiet_NaN();

// Follows one object for `seconds` from t0, moving from (x0, y0) at (vx, vy),
// its top `height_m` above the floor.
int follow(AlarmLogic& logic, double t0, double seconds, float x_px, double x0, double y0, double vx,
           double vy, double route0 = 5.0, double height_m = kUnknownHeight) {
  int alarms = 0;
  for (double t = 0.0; t <= seconds + 1e-9; t += 1.0 / 15.0) {
    TrackObservation o = placed(t0 + t, route0 + 0.25 * t, x_px, x0 + vx * t, y0 + vy * t);
    o.height_m = height_m;
    alarms += logic.update(o).has_value() ? 1 : 0;
  }
  logic.update(seen(t0 + seconds + 0.1, route0, x_px, false));
  return alarms;
}

TEST(AlarmLogic, AWalkerFoundAgainFarAwayIsTheSameObject) {
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));  // the pass started at 0 m
  EXPECT_EQ(follow(logic, 0.0, 2.0, 100.0f, 0.0, 8.0, 1.1, 0.0), 1);
  // 40 s later, 8 m away and at another bearing, still walking: the walker.
  EXPECT_EQ(follow(logic, 42.0, 2.0, 500.0f, 10.0, 8.0, -1.1, 0.0, 15.0), 0);
  // It turns (slow for a moment) soon after it was last seen: still it.
  EXPECT_EQ(follow(logic, 44.5, 1.0, 505.0f, 7.6, 8.0, -0.1, 0.0, 15.0), 0);
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, AStillObjectWhoseFootJumpsAlongTheLineOfSightIsStill) {
  // Corridor seed 2: a suitcase 3 m ahead, its blob still growing downwards
  // as the robot approaches, so its foot (and range) moves towards the robot
  // 0.3 m/s faster than the robot closes in. Judged walking, the same
  // suitcase passed close by 14 s later was a second alarm.
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  int alarms = 0;
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0) {
    const double robot_x = 2.0 + 0.25 * t;
    const double range = 3.0 - 0.55 * t;  // true range 3.0 - 0.25 t, plus the foot's drift
    alarms += logic.update(placed(10.0 + t, robot_x, 20.0f, robot_x + range, 0.3, range)) ? 1 : 0;
  }
  EXPECT_EQ(alarms, 1);
  logic.update(seen(11.2, 2.3, 20.0f, false));  // lost while the robot turns
  // Beside it, 2 s later, from the side: the same suitcase.
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0)
    alarms += logic.update(placed(13.0 + t, 4.6, 300.0f, 4.9, 0.6, 0.7)) ? 1 : 0;
  EXPECT_EQ(alarms, 1);
}

TEST(AlarmLogic, AFarStillObjectWhoseFootJumpsARowBandIsNotAWalker) {
  // Lab seed 4: the suitcase 5 m to the side; over its half second as a
  // candidate its blob's lowest row rose, so its foot went from 4.87 m to
  // 6.30 m away along the line of sight (29 %). With a range error of 20 %
  // that was a walker; seen still on its spot 4 s later it was a second alarm.
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  int alarms = 0;
  for (double t = 0.0; t <= 0.6; t += 1.0 / 15.0) {
    const double range = t < 0.3 ? 4.87 : 6.30;
    alarms += logic.update(placed(20.0 + t, 5.0 + 0.25 * t, 180.0f, 5.0, range, range)) ? 1 : 0;
  }
  EXPECT_EQ(alarms, 1);
  logic.update(seen(20.8, 5.2, 180.0f, false));
  // From 1 m further on, its foot where it stands: the same suitcase.
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0)
    alarms += logic.update(placed(24.0 + t, 6.0 + 0.25 * t, 200.0f, 5.0, 5.0, 5.1)) ? 1 : 0;
  EXPECT_EQ(alarms, 1);
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, AnObjectShorterThanAPersonDoesNotWalk) {
  // Lab seed 4: the suitcase 5 m to the side; over its half second as a
  // candidate its foot jumped from 6.30 m to 4.87 m along the line of sight
  // (within the range error) and 0.14 m across the view: 0.26 m/s, a walker
  // by its foot, and seen still on its spot 4 s later it alarmed again. Its
  // top 0.5 m above the floor, it is no walker.
  for (const double height : {kUnknownHeight, 0.5}) {
    AlarmLogic logic({}, kSpec, "robust");
    logic.update(seen(0.0, 0.0, 0.0f, false));
    for (double t = 0.0; t <= 0.6; t += 1.0 / 15.0) {
      const double range = t < 0.3 ? 6.30 : 4.87;
      TrackObservation o = placed(20.0 + t, 5.0 + 0.25 * t, 180.0f, 5.0 + 0.26 * t, range, range);
      o.height_m = height;
      logic.update(o);
    }
    logic.update(seen(20.8, 5.2, 180.0f, false));
    EXPECT_EQ(logic.alarmsRaised(), 1u);
    for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0) {
      TrackObservation o = placed(24.0 + t, 6.0 + 0.25 * t, 200.0f, 5.0, 5.6, 5.7);
      o.height_m = height;
      logic.update(o);
    }
    EXPECT_EQ(logic.alarmsRaised(), std::isnan(height) ? 2u : 1u) << "height " << height;
  }
}

TEST(AlarmLogic, APersonStandingLongAfterItWalkedIsTheWalker) {
  // vigil demo: the walker alarmed at 7.5 m along the route; 25 s after it
  // was last seen it stood turning at its path's end, 1 m from there, its
  // foot still: without its height a new still object, a second alarm.
  for (const double height : {kUnknownHeight, 1.8}) {
    AlarmLogic logic({}, kSpec, "robust");
    logic.update(seen(0.0, 0.0, 0.0f, false));
    EXPECT_EQ(follow(logic, 0.0, 2.0, 100.0f, 0.0, 8.0, 1.1, 0.0, 5.0, height), 1);
    EXPECT_EQ(follow(logic, 27.0, 1.0, 140.0f, 3.0, 8.6, 0.05, 0.0, 9.0, height), std::isnan(height) ? 1 : 0)
        << "height " << height;
  }
  // A suitcase there, as short as one: still, so not the walker.
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  EXPECT_EQ(follow(logic, 0.0, 2.0, 100.0f, 0.0, 8.0, 1.1, 0.0, 5.0, 1.8), 1);
  EXPECT_EQ(follow(logic, 27.0, 1.0, 140.0f, 3.0, 8.6, 0.0, 0.0, 9.0, 0.6), 1);
  // And it walks on from where it stood: the walker still.
  EXPECT_EQ(follow(logic, 29.0, 1.0, 150.0f, 3.5, 8.6, 1.1, 0.0, 9.5, 1.8), 0);
  EXPECT_EQ(logic.alarmsRaised(), 2u);
}

TEST(AlarmLogic, AWalkerComingStraightAtTheRobotIsAWalker) {
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  // 3 m ahead, walking at the robot at 1.1 m/s: 0.55 m in 0.5 s, more than
  // the range error (0.6 m) allows for only once followed a little longer.
  EXPECT_EQ(follow(logic, 10.0, 1.5, 20.0f, 5.0, 0.0, -1.1, 0.0, 2.0), 1);
  // Re-found 3 s later 2 m to the side, walking across the view: the same walker.
  EXPECT_EQ(follow(logic, 14.5, 1.0, 200.0f, 4.5, 2.0, -1.1, 0.0, 3.0), 0);
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, AStillObjectNearTheWalkersPathIsANewObject) {
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));  // the pass started at 0 m
  EXPECT_EQ(follow(logic, 0.0, 2.0, 100.0f, 0.0, 8.0, 1.1, 0.0), 1);
  // A suitcase 10 s later, 1.5 m from where the walker was: still, so not the walker.
  EXPECT_EQ(follow(logic, 12.0, 2.0, 300.0f, 2.0, 6.5, 0.0, 0.0), 1);
  // Passed by the robot and seen again from the other side: the suitcase again.
  EXPECT_EQ(follow(logic, 20.0, 2.0, 620.0f, 2.3, 6.4, 0.0, 0.0, 9.0), 0);
  EXPECT_EQ(logic.alarmsRaised(), 2u);
}

TEST(AlarmLogic, AFootThatJumpsFasterThanAnyoneWalksDoesNotAlarm) {
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));  // the pass started at 0 m
  // 6 m/s: the foot row jumping between blobs, not one object.
  EXPECT_EQ(follow(logic, 0.0, 1.5, 100.0f, 0.0, 8.0, 6.0, 0.0), 0);
  EXPECT_EQ(logic.alarmsRaised(), 0u);
}

// Two filters at once (AnomalyTaskParams::targets): the object memory is
// shared, each filter is followed on its own.
TEST(AlarmLogic, TwoFiltersOnTwoObjectsAlarmTwiceAndOnOneObjectOnce) {
  AlarmLogic logic = twoFiltersStarted();
  // A walker (filter 0) and, 3 m from it, a suitcase (filter 1), the same frames.
  int walker = 0;
  int suitcase = 0;
  for (double t = 0.0; t <= 2.0; t += 1.0 / 15.0) {
    walker += logic.update(placed(5.0 + t, 2.0 + 0.25 * t, 100.0f, 4.0 + 1.1 * t, 6.0), 0) ? 1 : 0;
    suitcase += logic.update(placed(5.0 + t, 2.0 + 0.25 * t, 400.0f, 3.0, -2.0), 1) ? 1 : 0;
  }
  EXPECT_EQ(walker, 1);
  EXPECT_EQ(suitcase, 1);
  // Both filters on one new object from the same frame (before either had
  // confirmed, both masks had it): one alarm.
  int both = 0;
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0) {
    both += logic.update(placed(20.0 + t, 6.0, 250.0f, 9.0, 3.0), 0) ? 1 : 0;
    both += logic.update(placed(20.0 + t, 6.0, 251.0f, 9.0, 3.0), 1) ? 1 : 0;
  }
  EXPECT_EQ(both, 1);
  EXPECT_EQ(logic.alarmsRaised(), 3u);
}

TEST(AlarmLogic, AStillObjectBesideAWalkerFollowedByTheOtherFilterIsNew) {
  // Lab seed 1: filter 0 follows the walker, filter 1 finds the suitcase
  // 1 m from it. Alone, a still sighting that near a walker seen just now is
  // "the walker, stopped"; but the walker is seen at this instant elsewhere.
  AlarmLogic logic = twoFiltersStarted();
  int alarms = 0;
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0)
    alarms += logic.update(placed(5.0 + t, 2.0, 100.0f, 4.0 + 1.1 * t, 3.0), 0) ? 1 : 0;
  EXPECT_EQ(alarms, 1);
  for (double t = 1.0 + 1.0 / 15.0; t <= 2.5; t += 1.0 / 15.0) {
    alarms +=
        logic.update(placed(5.0 + t, 2.0, 100.0f + static_cast<float>(t), 4.0 + 1.1 * t, 3.0), 0) ? 1 : 0;
    alarms += logic.update(placed(5.0 + t, 2.0, 160.0f, 5.5, 3.5), 1) ? 1 : 0;
  }
  EXPECT_EQ(alarms, 2);
  // Filter 0 alone, the same sightings: the suitcase is taken for the walker.
  AlarmLogic single({}, kSpec, "robust");
  single.update(seen(0.0, 0.0, 0.0f, false));
  int single_alarms = 0;
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0)
    single_alarms += single.update(placed(5.0 + t, 2.0, 100.0f, 4.0 + 1.1 * t, 3.0)) ? 1 : 0;
  single.update(seen(6.1, 2.0, 100.0f, false));
  for (double t = 1.2; t <= 2.5; t += 1.0 / 15.0)
    single_alarms += single.update(placed(5.0 + t, 2.0, 160.0f, 5.5, 3.5)) ? 1 : 0;
  EXPECT_EQ(single_alarms, 1);
}

TEST(AlarmLogic, ASightingOnTheVerySpotOfARememberedObjectIsIt) {
  // Corridor seed 2: the second filter slid onto the suitcase, already
  // alarmed, from beside it; over its first half second its foot moved, and
  // "walking" it was not taken for the still suitcase: a second alarm.
  AlarmLogic logic = twoFiltersStarted();
  EXPECT_EQ(follow(logic, 10.0, 1.0, 300.0f, 3.55, 0.28, 0.0, 0.0), 1);
  int alarms = 0;
  for (double t = 0.0; t <= 0.6; t += 1.0 / 15.0) {
    const double x = 3.54 - 1.0 * (0.6 - t);  // slides 0.6 m onto it in 0.6 s
    alarms += logic.update(placed(20.0 + t, 6.0, 330.0f + static_cast<float>(t), x, 0.27, 2.8), 1) ? 1 : 0;
  }
  EXPECT_EQ(alarms, 0);
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, ACandidateOnARememberedObjectDoesNotHideTheWalkerFromItsMemory) {
  // Lab seed 2: the walker passed the suitcase (both alarmed) and was found
  // again 3.5 m further on while filter 1 was taking up the suitcase afresh,
  // its candidate nearer to the walker's last sighting than the walker now.
  // That candidate is the suitcase (on its very spot), not the walker: the
  // walker's memory stays open to filter 0, and no second walker alarm.
  AlarmLogic logic = twoFiltersStarted();
  int alarms = 0;
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0)  // the walker, crossing at 1.1 m/s
    alarms +=
        logic.update(placed(1.0 + t, 2.0, 200.0f + static_cast<float>(t), 6.2 + 1.1 * t, -0.5), 0) ? 1 : 0;
  logic.update(seen(1.1, 2.0, 200.0f, false), 0);
  EXPECT_EQ(alarms, 1);
  for (double t = 0.0; t <= 0.8; t += 1.0 / 15.0)  // the suitcase, 2.3 m from where the walker was
    alarms += logic.update(placed(3.5 + t, 2.5, 160.0f, 5.17, 0.43), 1) ? 1 : 0;
  logic.update(seen(4.4, 2.5, 160.0f, false), 1);
  EXPECT_EQ(alarms, 2);
  for (int k = 0; k <= 12; ++k) {
    const double t = 4.5 + k / 15.0;
    alarms += logic.update(placed(t, 2.6, 300.0f + static_cast<float>(k), 8.0 + 0.07 * k, 2.93), 0) ? 1 : 0;
    if (k >= 1) alarms += logic.update(placed(t, 2.6, 160.0f, 5.22, 0.61), 1) ? 1 : 0;
  }
  EXPECT_EQ(alarms, 2);
  EXPECT_EQ(logic.alarmsRaised(), 2u);
}

TEST(AlarmLogic, ASightingOnARememberedSpotIsThatObjectWhateverIsFollowedBesideIt) {
  // Corridor seed 2 (tie_share 0.8): filter 0 follows the walker past the
  // suitcase, 14.6 deg from it, as filter 1 takes the suitcase up afresh.
  // "Followed by another just now at the same azimuth" made that the walker
  // and moved the walker's memory onto the suitcase; found again elsewhere a
  // few seconds later, the walker alarmed a second time.
  AlarmLogic logic = twoFiltersStarted();
  int alarms = 0;
  for (double t = 0.0; t <= 0.8; t += 1.0 / 15.0)  // the suitcase, az 172.4
    alarms += logic.update(placed(1.0 + t, 2.0, 344.8f, 3.57, 0.25), 1) ? 1 : 0;
  logic.update(seen(1.9, 2.0, 344.8f, false), 1);
  EXPECT_EQ(alarms, 1);
  for (int k = 0; k <= 27; ++k) {  // the walker, az 187, crossing at 1.1 m/s
    const double t = 2.0 + k / 15.0;
    alarms += logic.update(placed(t, 2.2, 374.0f, 3.28, -3.0 + 1.1 * (t - 2.0)), 0) ? 1 : 0;
    if (k >= 16) alarms += logic.update(placed(t, 2.2, 344.8f, 3.56, 0.22), 1) ? 1 : 0;
  }
  logic.update(seen(3.9, 2.2, 374.0f, false), 0);
  EXPECT_EQ(alarms, 2);
  for (int k = 1; k <= 30; ++k)  // filter 1 stays on the suitcase
    logic.update(placed(3.9 + k / 15.0, 2.3, 344.8f, 3.56, 0.22), 1);
  for (int k = 0; k <= 10; ++k) {  // the walker again, az 189.7, 2.8 m on
    const double t = 6.0 + k / 15.0;
    alarms += logic.update(placed(t, 2.4, 379.4f, 6.04 + 1.0 * (t - 6.0), -1.09), 0) ? 1 : 0;
    alarms += logic.update(placed(t, 2.4, 344.8f, 3.56, 0.22), 1) ? 1 : 0;
  }
  EXPECT_EQ(alarms, 2);
  EXPECT_EQ(logic.alarmsRaised(), 2u);
}

TEST(AlarmLogic, TwoFiltersTakingUpOneBlobDoNotHideItsMemoryFromEachOther) {
  // Corridor seed 6: both filters took the walker up again 2 m from where it
  // was last seen, 1.8 s before; each one's candidate, on the same blob, was a hair nearer
  // to the walker's memory than the other's sighting, so neither was the
  // walker and it alarmed twice.
  AlarmLogic logic = twoFiltersStarted();
  int alarms = 0;
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0)  // the walker, crossing at 1.1 m/s
    alarms += logic.update(placed(1.0 + t, 2.0, 700.0f, 6.1 + 1.1 * t, -0.13), 0) ? 1 : 0;
  logic.update(seen(2.1, 2.0, 700.0f, false), 0);
  EXPECT_EQ(alarms, 1);
  for (int k = 0; k <= 12; ++k) {  // found again by both, 2 m on
    const double t = 2.6 + k / 15.0;
    const double x = 9.24 + 0.005 * k;
    alarms += logic.update(placed(t, 2.5, 705.0f, x, -0.08), 0) ? 1 : 0;
    if (k >= 1) alarms += logic.update(placed(t, 2.5, 705.6f, x - 0.02, -0.06), 1) ? 1 : 0;
  }
  EXPECT_EQ(alarms, 1);
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

// A sighting placed where the geometry puts it: the range is the distance
// from the robot, at (route_m, 0).
TrackObservation placedAt(double t_s, double route_m, float x_px, double x_m, double y_m) {
  return placed(t_s, route_m, x_px, x_m, y_m, std::hypot(x_m - route_m, y_m));
}

// The panorama column (kSpec: 720 px = 360 deg) of (x_m, y_m) seen from a
// robot at (route_m, 0) heading along x.
float columnOf(double route_m, double x_m, double y_m) {
  double deg = std::atan2(y_m, x_m - route_m) * 180.0 / M_PI;
  if (deg < 0.0) deg += 360.0;
  return static_cast<float>(deg * 2.0);
}

// Where a foot seen `range_m` away along the bearing to (x_m, y_m) lies.
TrackObservation placedAlong(double t_s, double route_m, float x_px, double x_m, double y_m, double range_m) {
  const double b = std::atan2(y_m, x_m - route_m);
  return placed(t_s, route_m, x_px, route_m + range_m * std::cos(b), range_m * std::sin(b), range_m);
}

TEST(AlarmLogic, AFollowedWalkersFootHiddenForAFrameKeepsItsRange) {
  // Office seed 2: the walker 4.5 m away behind a partition, its legs hidden
  // for a frame: the blob's lowest pixel placed it 11 m out along its
  // bearing, the memory went there, and found again 1.2 s later 1.5 m from
  // where it really was, it alarmed a second time.
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  int alarms = 0;
  double t = 10.0;
  for (; t <= 11.0; t += 1.0 / 15.0)
    alarms += logic.update(placedAt(t, 5.0 + 0.25 * (t - 10.0), 100.0f, 5.0 + (t - 10.0), 4.5)) ? 1 : 0;
  EXPECT_EQ(alarms, 1);
  alarms += logic.update(placedAlong(t, 5.27, 102.0f, 6.1, 4.5, 11.0)) ? 1 : 0;
  logic.update(seen(t + 0.07, 5.27, 102.0f, false));
  for (double u = 0.0; u <= 0.8; u += 1.0 / 15.0)
    alarms += logic.update(placedAt(t + 1.2 + u, 5.6 + 0.25 * u, 110.0f, 7.5 + u, 3.0)) ? 1 : 0;
  EXPECT_EQ(alarms, 1);
}

TEST(AlarmLogic, AFootBeyondTheRangeCapIsFoundByBearingAndKeepsThePlace) {
  // Lab seed 3: the walker found again by a track whose foot was never on the
  // floor (12 m, the cap): placed there, it moved the walker's memory 6 m
  // off, and the walker seen properly 1 s later alarmed again.
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  int alarms = 0;
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0)
    alarms += logic.update(placedAt(10.0 + t, 5.0, 100.0f, 6.0 + 0.5 * t, 3.0)) ? 1 : 0;
  logic.update(seen(11.1, 5.0, 100.0f, false));
  EXPECT_EQ(alarms, 1);
  for (double t = 0.0; t <= 0.8; t += 1.0 / 15.0)  // its legs hidden: a foot at the horizon
    alarms += logic.update(placedAlong(12.0 + t, 5.2, 104.0f, 6.6, 3.0, 12.0)) ? 1 : 0;
  logic.update(seen(12.9, 5.2, 104.0f, false));
  for (double t = 0.0; t <= 0.8; t += 1.0 / 15.0)
    alarms += logic.update(placedAt(13.9 + t, 5.5, 110.0f, 7.1 + 0.5 * t, 3.0)) ? 1 : 0;
  EXPECT_EQ(alarms, 1);
  EXPECT_EQ(logic.alarmsRaised(), 1u);
}

TEST(AlarmLogic, AFilterSlidingOntoANearerBlobLeavesTheWalkersMemory) {
  // Lab seed 1: the filter on the walker slid onto the suitcase 3 m nearer,
  // 5 degrees off: followed on, the walker's memory moved onto the suitcase,
  // which never alarmed (and the walker, found again, did a second time).
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  int alarms = 0;
  for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0)
    alarms += logic.update(placedAt(10.0 + t, 4.0, 100.0f, 7.5, 1.2 + t)) ? 1 : 0;
  EXPECT_EQ(alarms, 1);
  for (double t = 1.0 + 1.0 / 15.0; t <= 2.5; t += 1.0 / 15.0)
    alarms += logic.update(placedAt(10.0 + t, 4.0, 110.0f, 5.0, 0.2)) ? 1 : 0;
  EXPECT_EQ(alarms, 2) << "the suitcase is an object of its own";
}

TEST(AlarmLogic, APersonSoonOnAnotherPersonsLineOfSightIsTheWalker) {
  // Lab seed 3 with saturated_window_pixels 450: the walker passing the
  // robot, its legs lost against the striped floor, was placed 10 m away
  // (the blob's foot too high); 0.7 s later, legs found, 3.5 m away, 13 deg
  // on: 6.7 m from its memory, more than a walk and the range error allow.
  // Sightings from a robot at (route, 0), 15 a second, `range` from it.
  const auto sighted = [](AlarmLogic& logic, double t0, double seconds, double route0, double bearing_deg,
                          double range0, double range_rate, double height_m) {
    int alarms = 0;
    for (double t = 0.0; t <= seconds + 1e-9; t += 1.0 / 15.0) {
      const double route = route0 + 0.25 * t;
      const double range = range0 + range_rate * t;
      const double bearing = bearing_deg * M_PI / 180.0;
      const double x = route + range * std::cos(bearing);
      const double y = range * std::sin(bearing);
      TrackObservation o = placedAt(t0 + t, route, columnOf(route, x, y), x, y);
      o.height_m = height_m;
      alarms += logic.update(o).has_value() ? 1 : 0;
    }
    logic.update(seen(t0 + seconds + 0.1, route0, 0.0f, false));
    return alarms;
  };
  for (const double height : {kUnknownHeight, 1.8}) {
    AlarmLogic logic({}, kSpec, "robust");
    logic.update(seen(0.0, 0.0, 0.0f, false));
    // Followed 2 s walking away at 1.1 m/s, 30 deg off, 10 m at the end.
    EXPECT_EQ(sighted(logic, 10.0, 2.0, 5.0, 30.0, 7.8, 1.1, height), 1);
    // 17 deg off, 3.5 m away, standing.
    EXPECT_EQ(sighted(logic, 12.67, 1.0, 5.67, 17.0, 3.5, 0.0, height), std::isnan(height) ? 1 : 0)
        << "height " << height;
  }
  // Far from its line of sight (60 deg on) it is someone else.
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  EXPECT_EQ(sighted(logic, 10.0, 2.0, 5.0, 30.0, 7.8, 1.1, 1.8), 1);
  EXPECT_EQ(sighted(logic, 12.67, 1.0, 5.67, 90.0, 3.5, 0.0, 1.8), 1);
}

TEST(AlarmLogic, APersonBehindAStillObjectIsNotIt) {
  // Lab seed 1 with looser upright blobs: the filter on the suitcase (5.2 m
  // along, 3 m ahead) found the walker 2.1 m behind it, 8 degrees off, within
  // the suitcase's range error, still: the suitcase's memory went with the walker,
  // who did not alarm, and the suitcase, seen again from farther on, did a
  // second time. Followed on (the walker's range held at the suitcase's, as
  // for a hidden foot) or judged afresh after the track was lost between.
  for (const bool lost_between : {false, true}) {
    AlarmLogic logic({}, kSpec, "robust");
    logic.update(seen(0.0, 0.0, 0.0f, false));
    int alarms = 0;
    for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0) {
      const double route = 2.2 + 0.1 * t;
      TrackObservation o = placedAt(20.0 + t, route, columnOf(route, 5.2, 0.25), 5.2, 0.25);
      o.height_m = 0.5;
      alarms += logic.update(o) ? 1 : 0;
    }
    EXPECT_EQ(alarms, 1);
    if (lost_between) logic.update(seen(21.1, 2.31, 20.0f, false));
    for (double t = 1.2; t <= 3.0; t += 1.0 / 15.0) {
      const double route = 2.2 + 0.1 * t;
      // Standing: not judged walking, which alone would keep it from the
      // suitcase.
      const double x = 7.2;
      const double y = 0.9;
      TrackObservation o = placedAt(20.0 + t, route, columnOf(route, x, y), x, y);
      o.height_m = 1.7;
      alarms += logic.update(o) ? 1 : 0;
    }
    EXPECT_EQ(alarms, 2) << "the walker is someone of its own; lost between: " << lost_between;
    logic.update(seen(23.1, 2.5, 100.0f, false));
    for (double t = 0.0; t <= 1.0; t += 1.0 / 15.0) {
      const double route = 8.8 + 0.1 * t;
      TrackObservation o = placedAt(40.0 + t, route, columnOf(route, 5.2, 0.25), 5.2, 0.25);
      o.height_m = 0.5;
      alarms += logic.update(o) ? 1 : 0;
    }
    EXPECT_EQ(alarms, 2) << "the suitcase, seen again, is the one remembered; lost between: " << lost_between;
  }
}

TEST(AlarmLogic, AWalkerPassingAStillObjectAsOneBlobLeavesItsMemory) {
  // Lab seed 5 with upright_min_aspect 1.5: the walker passing the suitcase,
  // the two one blob of a person's height on the suitcase's spot; the
  // suitcase's memory became the walker's and went with it, and the
  // suitcase, seen again, alarmed a second time.
  AlarmLogic logic({}, kSpec, "robust");
  logic.update(seen(0.0, 0.0, 0.0f, false));
  EXPECT_EQ(follow(logic, 0.0, 2.0, 100.0f, 6.0, 1.0, 0.0, 0.0, 5.0, 0.6), 1);    // the suitcase
  EXPECT_EQ(follow(logic, 3.0, 2.0, 300.0f, 12.0, 4.0, -1.1, 0.0, 5.5, 1.8), 1);  // the walker
  // The walker through the suitcase's spot and on, one filter on it throughout.
  EXPECT_EQ(follow(logic, 8.0, 3.0, 100.0f, 5.5, 1.0, 1.1, 0.0, 6.0, 1.8), 0);
  // The suitcase alone again: remembered where it stands.
  EXPECT_EQ(follow(logic, 15.0, 2.0, 200.0f, 6.0, 1.0, 0.0, 0.0, 7.0, 0.6), 0);
  EXPECT_EQ(logic.alarmsRaised(), 2u);
}

TEST(AlarmLogic, AWalkingSightingIsNotHiddenByAnotherFiltersCandidate) {
  // Lab seed 1: the walker lost at 4.4 m and found again 2.9 s later, 2.6 m
  // on; the other filter's candidate on the suitcase, its foot jumping
  // (unsure), lay nearer to the walker's memory and hid it: a second alarm.
  AlarmLogic logic = twoFiltersStarted();
  int alarms = 0;
  for (double t = 117.0; t <= 119.0; t += 1.0 / 15.0)
    alarms += logic.update(placedAt(t, 3.5, 40.0f, 7.64, 0.28 - (119.0 - t)), 0) ? 1 : 0;
  logic.update(seen(119.07, 3.5, 40.0f, false), 0);
  EXPECT_EQ(alarms, 1);
  for (int k = 0; k <= 8; ++k) {  // the walker's candidate decides at k = 8, 0.53 s on
    const double t = 121.37 + k / 15.0;
    // The suitcase's candidate, taken up a frame later: still a candidate.
    if (k >= 1) {
      const double y = 1.4 - 0.84 * (k - 1) / 7.0;  // its foot jumping towards the robot
      alarms += logic.update(placed(t - 0.03, 4.0, 300.0f, 6.13, y, std::hypot(2.13, y)), 1) ? 1 : 0;
    }
    alarms += logic.update(placedAt(t, 4.0, 80.0f, 7.6 + 0.02 * k, 2.35 + 0.075 * k), 0) ? 1 : 0;
  }
  EXPECT_EQ(logic.alarmsRaised(), 1u) << "the walker is the walker";
}

TEST(AlarmLogic, ClearBlobColumnsTakesTheWholeBlobAndNothingBeyondIt) {
  cv::Mat mask = cv::Mat::zeros(128, 720, CV_8UC1);
  mask(cv::Rect(100, 20, 80, 100)).setTo(255);  // a near walker, 80 columns wide
  mask(cv::Rect(182, 60, 10, 10)).setTo(255);   // a suitcase past one empty column
  dsp::TrackEstimate e;
  e.x_px = 140.0f;
  e.y_px = 64.0f;
  clearBlobColumns(mask, e, 25, 180);
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(0, 0, 182, 128))), 0);
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(182, 0, 10, 128))), 100);
  // Across the seam; the window is cleared even where it is empty.
  mask.setTo(0);
  mask(cv::Rect(700, 50, 20, 20)).setTo(255);
  mask(cv::Rect(0, 50, 30, 20)).setTo(255);
  e.x_px = 5.0f;
  clearBlobColumns(mask, e, 25, 180);
  EXPECT_EQ(cv::countNonZero(mask), 0);
  // At most max_columns: a band of pixels across the whole panorama.
  mask.setTo(0);
  mask.row(10).setTo(255);
  e.x_px = 360.0f;
  clearBlobColumns(mask, e, 25, 180);
  EXPECT_EQ(cv::countNonZero(mask), 720 - 180);
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(270, 0, 180, 128))), 0);
}

TEST(AlarmLogic, FootRangeFromTheCameraHeight) {
  AlarmParams p;  // camera 1.30 m above the floor, range capped at 12 m
  EXPECT_NEAR(footRange(-45.0, p), 1.30, 1e-12);
  EXPECT_NEAR(footRange(-30.0, p), 1.30 / std::tan(30.0 * 3.14159265358979323846 / 180.0), 1e-12);
  EXPECT_EQ(footRange(-1.0, p), 12.0);  // 74 m: capped
  EXPECT_EQ(footRange(0.0, p), 12.0);
  EXPECT_EQ(footRange(10.0, p), 12.0);
}

TEST(AlarmLogic, FootRowIsTheLowestRowOfTheBlobUnderTheEstimate) {
  cv::Mat mask = cv::Mat::zeros(128, 720, CV_8UC1);
  mask(cv::Rect(100, 40, 20, 50)).setTo(255);  // rows 40..89
  mask(cv::Rect(100, 92, 20, 3)).setTo(255);   // a 2-row gap, then rows 92..94
  mask(cv::Rect(100, 110, 20, 5)).setTo(255);  // another blob further down, beyond the gap
  dsp::TrackEstimate e;
  e.x_px = 110.0f;
  e.y_px = 60.0f;
  EXPECT_FLOAT_EQ(footRow(mask, e, 25), 94.5f);
  // Across the seam: a blob at columns 710..719 and 0..9, the estimate at column 2.
  mask.setTo(0);
  mask(cv::Rect(710, 30, 10, 20)).setTo(255);
  mask(cv::Rect(0, 30, 10, 30)).setTo(255);
  e.x_px = 2.0f;
  e.y_px = 35.0f;
  EXPECT_FLOAT_EQ(footRow(mask, e, 25), 59.5f);
  // Nothing at or below the estimate: its own row.
  e.y_px = 100.0f;
  EXPECT_FLOAT_EQ(footRow(mask, e, 25), 100.0f);
}

TEST(AlarmLogic, TopRowIsTheHighestRowOfTheBlobUnderTheEstimate) {
  cv::Mat mask = cv::Mat::zeros(128, 720, CV_8UC1);
  mask(cv::Rect(100, 40, 20, 50)).setTo(255);  // rows 40..89: the body
  mask(cv::Rect(100, 31, 20, 5)).setTo(255);   // a 4-row gap (the neck), then the head 31..35
  mask(cv::Rect(100, 10, 20, 5)).setTo(255);   // another blob further up, beyond the gap
  dsp::TrackEstimate e;
  e.x_px = 110.0f;
  e.y_px = 60.0f;
  EXPECT_FLOAT_EQ(topRow(mask, e, 25), 30.5f);
  // Across the seam.
  mask.setTo(0);
  mask(cv::Rect(710, 30, 10, 20)).setTo(255);
  mask(cv::Rect(0, 20, 10, 30)).setTo(255);
  e.x_px = 2.0f;
  e.y_px = 35.0f;
  EXPECT_FLOAT_EQ(topRow(mask, e, 25), 19.5f);
  // Nothing at or above the estimate: its own row.
  e.y_px = 10.0f;
  EXPECT_FLOAT_EQ(topRow(mask, e, 25), 10.0f);
}

TEST(AlarmLogic, ObjectHeightFromTheFootsRange) {
  const AlarmParams p;  // camera 1.30 m up, range cap 12 m
  EXPECT_NEAR(objectHeight(0.0, 3.0, p), 1.30, 1e-12);
  EXPECT_NEAR(objectHeight(-45.0, 1.0, p), 0.30, 1e-12);
  EXPECT_NEAR(objectHeight(45.0, 0.5, p), 1.80, 1e-12);
  EXPECT_TRUE(std::isnan(objectHeight(5.0, 12.0, p)));  // the foot at the cap placed nothing
}

TEST(AlarmSnapshot, LiveWithMaskBesideTheReference) {
  cv::Mat live(128, 720, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::Mat ref(128, 720, CV_8UC3, cv::Scalar(200, 100, 50));
  cv::Mat mask(128, 720, CV_8UC1, cv::Scalar(0));
  mask(cv::Rect(100, 50, 20, 20)).setTo(255);
  AlarmEvent e;
  e.id = 3;
  e.x_px = 110;
  e.y_px = 60;
  const std::vector<float> xs{400.0f}, ys{20.0f};
  const cv::Mat sheet = composeAlarmSnapshot(live, ref, mask, xs, ys, e, 25);
  ASSERT_EQ(sheet.cols, 1440);
  ASSERT_GT(sheet.rows, 128);
  const int top = sheet.rows - 128;
  EXPECT_EQ(sheet.at<cv::Vec3b>(top + 5, 5), cv::Vec3b(10, 20, 30));          // live, untouched
  EXPECT_GT(sheet.at<cv::Vec3b>(top + 60, 110)[2], 120);                      // masked: tinted red
  EXPECT_EQ(sheet.at<cv::Vec3b>(top + 20, 400), cv::Vec3b(0, 255, 255));      // a particle
  EXPECT_EQ(sheet.at<cv::Vec3b>(top + 5, 720 + 5), cv::Vec3b(200, 100, 50));  // the reference
}

TEST(RollColumns, MatchesNumpyRoll) {
  cv::Mat src(2, 5, CV_8UC3);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 5; ++x)
      src.at<cv::Vec3b>(y, x) =
          cv::Vec3b(static_cast<uchar>(x), static_cast<uchar>(y), static_cast<uchar>(x + y));
  cv::Mat dst;
  for (int k : {0, 1, 3, 5, -1, 7}) {
    dsp::rollColumns(src, k, dst);
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 5; ++x)
        EXPECT_EQ(dst.at<cv::Vec3b>(y, x), src.at<cv::Vec3b>(y, ((x - k) % 5 + 5) % 5)) << k;
  }
  // live = roll(ref, k) means theta_delta = -k * 2 pi / W (algorithms.md).
  EXPECT_EQ(dsp::liveShiftColumns(-3 * 2 * 3.14159265358979 / 720, 720), 3);
}

}  // namespace
}  // namespace vigil::app
