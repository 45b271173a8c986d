// Relative-orientation Kalman filter (paper §3.5, eq. 3; docs/algorithms.md §4).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "vigil/dsp/orientation_kalman.hpp"

using vigil::dsp::IccPeak;
using vigil::dsp::KalmanUpdateResult;
using vigil::dsp::OrientationKalman;
using vigil::dsp::OrientationKalmanParams;
using vigil::dsp::PeakChoice;
using vigil::dsp::selectOrientationMeasurement;

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
// With 1 deg per column, an image shift of s columns is theta_delta = -s deg.
IccPeak peakAtTheta(double theta_deg, double score) {
  return {-theta_deg, score};
}
}  // namespace

TEST(OrientationKalman, StartsFromItsFirstMeasurement) {
  OrientationKalman kf;
  EXPECT_FALSE(kf.initialised());
  kf.predict(0.3, 0.1, 0.1);  // ignored: nothing to predict yet
  EXPECT_DOUBLE_EQ(kf.theta_rad(), 0.0);
  EXPECT_EQ(kf.update(12.0 * kDeg), KalmanUpdateResult::kInitialised);
  EXPECT_TRUE(kf.initialised());
  EXPECT_NEAR(kf.theta_rad(), 12.0 * kDeg, 1e-12);
  EXPECT_NEAR(kf.variance_rad2(), kf.measurementVariance_rad2(), 1e-15);
}

TEST(OrientationKalman, PredictionFollowsEquation3) {
  OrientationKalmanParams p;
  OrientationKalman kf(p);
  ASSERT_EQ(kf.update(2.0 * kDeg), KalmanUpdateResult::kInitialised);
  const double p0 = kf.variance_rad2();
  // The robot turned 10 deg left by odometry where the teach run turned 7 deg:
  // it is now 3 deg further left of the reference.
  kf.predict(10.0 * kDeg, 7.0 * kDeg, 0.2);
  EXPECT_NEAR(kf.theta_rad(), 5.0 * kDeg, 1e-12);
  const double q = p.process_sigma_per_step_rad * p.process_sigma_per_step_rad +
                   p.process_sigma_per_sqrt_m_rad * p.process_sigma_per_sqrt_m_rad * 0.2 +
                   std::pow(p.rotation_noise_fraction * 10.0 * kDeg, 2) +
                   std::pow(p.rotation_noise_fraction * 7.0 * kDeg, 2);
  EXPECT_NEAR(kf.variance_rad2(), p0 + q, 1e-15);
  // Wraps through 180 deg.
  kf.predict(178.0 * kDeg, 0.0);
  EXPECT_NEAR(kf.theta_rad(), -177.0 * kDeg, 1e-12);
}

TEST(OrientationKalman, GateBoundaryComputedFromPAndR) {
  auto primed = [] {
    OrientationKalman kf;
    EXPECT_EQ(kf.update(0.0), KalmanUpdateResult::kInitialised);
    kf.predict(0.0, 0.0, 0.1);
    return kf;
  };
  OrientationKalman probe = primed();
  const double s = probe.variance_rad2() + probe.measurementVariance_rad2();
  const double boundary = std::sqrt(3.84 * s);  // nu^2 / S = 3.84
  std::printf("gate boundary %.3f deg (P %.3g, R %.3g rad^2)\n", boundary / kDeg, probe.variance_rad2(),
              probe.measurementVariance_rad2());

  OrientationKalman inside = primed();
  const double p_before = inside.variance_rad2();
  EXPECT_EQ(inside.update(0.97 * boundary), KalmanUpdateResult::kAccepted);
  const double k = p_before / s;
  EXPECT_NEAR(inside.theta_rad(), k * 0.97 * boundary, 1e-12);
  EXPECT_NEAR(inside.variance_rad2(), (1.0 - k) * p_before, 1e-15);

  OrientationKalman outside = primed();
  EXPECT_EQ(outside.update(-1.03 * boundary), KalmanUpdateResult::kRejected);
  EXPECT_DOUBLE_EQ(outside.theta_rad(), 0.0);
  EXPECT_DOUBLE_EQ(outside.variance_rad2(), p_before);
  EXPECT_EQ(outside.consecutiveRejections(), 1);
}

TEST(OrientationKalman, ReinitialisesAfterFiveConsecutiveRejections) {
  OrientationKalman kf;
  ASSERT_EQ(kf.update(0.0), KalmanUpdateResult::kInitialised);
  // Four outliers rejected, one good measurement resets the count.
  for (int i = 0; i < 4; ++i) {
    kf.predict(0.0, 0.0, 0.02);
    EXPECT_EQ(kf.update(30.0 * kDeg), KalmanUpdateResult::kRejected) << i;
  }
  kf.predict(0.0, 0.0, 0.02);
  EXPECT_EQ(kf.update(0.5 * kDeg), KalmanUpdateResult::kAccepted);
  EXPECT_EQ(kf.consecutiveRejections(), 0);
  // Now five in a row: the fifth re-initialises on itself.
  for (int i = 0; i < 4; ++i) {
    kf.predict(0.0, 0.0, 0.02);
    EXPECT_EQ(kf.update(30.0 * kDeg + i * 0.1 * kDeg), KalmanUpdateResult::kRejected) << i;
  }
  kf.predict(0.0, 0.0, 0.02);
  EXPECT_EQ(kf.update(30.4 * kDeg), KalmanUpdateResult::kReinitialised);
  EXPECT_NEAR(kf.theta_rad(), 30.4 * kDeg, 1e-12);
  EXPECT_NEAR(kf.variance_rad2(), kf.measurementVariance_rad2(), 1e-15);
  kf.predict(0.0, 0.0, 0.02);
  EXPECT_EQ(kf.update(30.0 * kDeg), KalmanUpdateResult::kAccepted);
}

TEST(OrientationKalman, TracksNoisyMeasurementsAndIgnoresOutliers) {
  OrientationKalman kf;
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 1.0 * kDeg);
  double truth = 3.0 * kDeg;
  int rejected = 0;
  double worst = 0.0;
  double sum2 = 0.0;
  double raw2 = 0.0;
  int n = 0;
  for (int i = 0; i < 300; ++i) {
    // True theta drifts as the robot's odometry heading differs from the teach
    // run's; the filter's prediction knows the odometry part.
    const double turn_now = 0.2 * kDeg * std::sin(0.05 * i);
    const double turn_teach = 0.1 * kDeg * std::cos(0.03 * i);
    truth += turn_now - turn_teach;
    kf.predict(turn_now, turn_teach, 0.0167);
    const bool outlier = i % 17 == 5;
    const double z = outlier ? truth + 25.0 * kDeg : truth + noise(rng);
    const KalmanUpdateResult r = kf.update(z);
    if (outlier && i > 0) {
      EXPECT_EQ(r, KalmanUpdateResult::kRejected) << i;
    }
    if (r == KalmanUpdateResult::kRejected) ++rejected;
    if (i > 20) {
      const double e = kf.theta_rad() - truth;
      worst = std::max(worst, std::abs(e));
      sum2 += e * e;
      if (!outlier) raw2 += (z - truth) * (z - truth);
      ++n;
    }
  }
  const double rms = std::sqrt(sum2 / n);
  const double raw_rms = std::sqrt(raw2 / n);
  std::printf("tracking: rms %.3f deg (raw measurements %.3f deg), worst %.3f deg, %d rejected\n", rms / kDeg,
              raw_rms / kDeg, worst / kDeg, rejected);
  // Steady state P ~ sqrt(Q R) ~ (0.63 deg)^2: clearly better than the raw
  // 1 deg measurements, and no outlier ever gets through (25 deg would show).
  EXPECT_LT(rms, 0.75 * raw_rms);
  EXPECT_LT(worst, 2.5 * kDeg);
  EXPECT_LE(rejected, 18 + 15);  // the 18 outliers and a few percent of the Gaussian ones
}

TEST(SelectOrientationMeasurement, NearestPeaksInterpolatedByFraction) {
  // Behind: true peak at +10 deg, a stronger false one at -40 deg.
  const std::array<IccPeak, 2> behind = {peakAtTheta(10.0, 0.3), peakAtTheta(-40.0, 0.5)};
  // Front: true peak at +14 deg.
  const std::array<IccPeak, 2> front = {peakAtTheta(-70.0, 0.6), peakAtTheta(14.0, 0.3)};
  const auto m = selectOrientationMeasurement(behind, front, 0.25, 8.0 * kDeg, 60.0 * kDeg, 1.0);
  ASSERT_TRUE(m.valid);
  EXPECT_EQ(m.references_used, 2);
  EXPECT_NEAR(m.theta_delta_rad, 11.0 * kDeg, 1e-12);
  // Degrees per column other than 1: 720 columns, 0.5 deg each.
  const std::array<IccPeak, 1> b2 = {IccPeak{-20.0, 0.3}};  // theta +10 deg
  const std::array<IccPeak, 1> f2 = {IccPeak{-28.0, 0.3}};  // theta +14 deg
  const auto m2 = selectOrientationMeasurement(b2, f2, 0.5, 0.0, 60.0 * kDeg, 0.5);
  EXPECT_NEAR(m2.theta_delta_rad, 12.0 * kDeg, 1e-12);
}

TEST(SelectOrientationMeasurement, SearchesOnlyWithin60DegreesOfThePrediction) {
  // The only peak of the front reference is the false one near 180 deg that
  // an along-route mismatch raises with the rear half zeroed.
  const std::array<IccPeak, 1> behind = {peakAtTheta(5.0, 0.3)};
  const std::array<IccPeak, 1> front = {peakAtTheta(178.0, 0.4)};
  const auto m = selectOrientationMeasurement(behind, front, 0.5, 0.0, 60.0 * kDeg, 1.0);
  ASSERT_TRUE(m.valid);
  EXPECT_EQ(m.references_used, 1);
  EXPECT_NEAR(m.theta_delta_rad, 5.0 * kDeg, 1e-12);
  const std::array<IccPeak, 1> far = {peakAtTheta(-61.0, 0.9)};
  EXPECT_FALSE(selectOrientationMeasurement(far, front, 0.5, 0.0, 60.0 * kDeg, 1.0).valid);
  // Interpolation on the circle: 179 and -179 deg average to 180, not 0.
  const std::array<IccPeak, 1> a = {peakAtTheta(179.0, 0.3)};
  const std::array<IccPeak, 1> b = {peakAtTheta(-179.0, 0.3)};
  const auto w = selectOrientationMeasurement(a, b, 0.5, 180.0 * kDeg, 60.0 * kDeg, 1.0);
  EXPECT_NEAR(std::abs(w.theta_delta_rad), 180.0 * kDeg, 1e-9);
}

TEST(SelectOrientationMeasurement, StrongestAnchorsInitialisation) {
  const std::array<IccPeak, 2> behind = {peakAtTheta(-20.0, 0.2), peakAtTheta(6.0, 0.35)};
  const std::array<IccPeak, 2> front = {peakAtTheta(-19.0, 0.4), peakAtTheta(8.0, 0.3)};
  // fraction 0.7: the front reference is nearer; its strongest peak (-19 deg)
  // anchors, the behind reference contributes its peak nearest -19 (-20).
  const auto m =
      selectOrientationMeasurement(behind, front, 0.7, 0.0, 60.0 * kDeg, 1.0, PeakChoice::kStrongest);
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.theta_delta_rad, -19.3 * kDeg, 1e-12);
  // And the filter uses that choice for its first measurement.
  OrientationKalman kf;
  EXPECT_EQ(kf.update(behind, front, 0.7), KalmanUpdateResult::kInitialised);
  EXPECT_NEAR(kf.theta_rad(), -19.3 * kDeg, 1e-12);
  // Once initialised it takes the peaks nearest its prediction.
  kf.predict(0.0, 0.0, 0.02);
  EXPECT_EQ(kf.update(behind, front, 0.7), KalmanUpdateResult::kAccepted);
  const std::array<IccPeak, 0> none{};
  kf.predict(0.0, 0.0, 0.02);
  EXPECT_EQ(kf.update(none, none, 0.5), KalmanUpdateResult::kNoMeasurement);
}
