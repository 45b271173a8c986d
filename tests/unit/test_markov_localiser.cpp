// Along-route Markov localisation (paper §3.4; docs/algorithms.md §3):
// known-answer tests of the prediction, and closed-loop runs on synthetic
// ICC observations along a straight and a curved route.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "vigil/dsp/markov_localiser.hpp"
#include "vigil/dsp/orientation_kalman.hpp"
#include "vigil/dsp/route_model.hpp"
#include "vigil/dsp/steering.hpp"

using vigil::dsp::IccPeak;
using vigil::dsp::MarkovLocaliser;
using vigil::dsp::MarkovParams;
using vigil::dsp::OdometryPose;
using vigil::dsp::ReferenceObservation;
using vigil::dsp::ReferencePolicy;
using vigil::dsp::ReferencePose;
using vigil::dsp::ReferenceSelector;
using vigil::dsp::ReferenceSelectorParams;
using vigil::dsp::RouteGeometry;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

// A teach run sampled every 1 cm along a path of straight segments and arcs,
// references chosen by the ReferenceSelector.
struct Segment {
  double length_m;
  double curvature_per_m;  // + = left turn
};

std::vector<ReferencePose> teach(const std::vector<Segment>& path, ReferenceSelectorParams params) {
  ReferenceSelector selector(params);
  std::vector<ReferencePose> refs;
  OdometryPose pose{};
  ReferencePose taken;
  if (selector.update(pose, &taken)) refs.push_back(taken);
  const double ds = 0.01;
  for (const Segment& s : path) {
    const int steps = static_cast<int>(std::lround(s.length_m / ds));
    for (int i = 0; i < steps; ++i) {
      // Midpoint heading: exact for arcs to second order.
      const double mid = pose.heading_rad + 0.5 * s.curvature_per_m * ds;
      pose.x_m += ds * std::cos(mid);
      pose.y_m += ds * std::sin(mid);
      pose.heading_rad = vigil::dsp::wrapToPi(pose.heading_rad + s.curvature_per_m * ds);
      if (selector.update(pose, &taken)) refs.push_back(taken);
    }
  }
  return refs;
}

const std::vector<Segment> kStraight = {{12.0, 0.0}};
// Straight, a 180 deg left turn of radius 1.5 m, straight, a 90 deg right
// turn of radius 1 m, straight: 12.3 m.
const std::vector<Segment> kCurved = {
    {2.0, 0.0}, {1.5 * kPi, 1.0 / 1.5}, {2.5, 0.0}, {0.5 * kPi, -1.0}, {1.5, 0.0}};

ReferenceSelectorParams spacing(double max_spacing_m, ReferencePolicy policy) {
  ReferenceSelectorParams p;
  p.policy = policy;
  p.max_spacing_m = max_spacing_m;
  p.fixed_spacing_m = max_spacing_m;
  return p;
}

struct SimConfig {
  double step_m = 0.25 / 15.0;  // 0.25 m/s at 15 Hz
  double odometry_scale = 1.0;  // odometry distance / true distance
  double odometry_noise_m = 0.002;
  double truth_start_m = 0.0;
  bool observe = true;
  // ICC score of a reference as a function of the robot's distance from it:
  // base + height * exp(-dx^2 / 2 w^2) + noise (a perfect corridor match
  // scores only 0.25-0.36, docs/algorithms.md §5).
  double score_base = 0.12;
  double score_height = 0.22;
  double score_width_m = 0.3;
  double score_noise = 0.02;
  int distractors = 3;  // extra peaks per reference at random orientations
  unsigned seed = 1;
};

struct SimResult {
  double max_abs_error_m = 0.0;  // after settle_m of travel
  double rms_error_m = 0.0;      // after settle_m of travel
  double final_error_m = 0.0;
  double travelled_m = 0.0;
};

SimResult simulate(const RouteGeometry& route, const SimConfig& cfg, double settle_m = 0.0) {
  MarkovLocaliser loc(route);
  std::mt19937 rng(cfg.seed);
  std::normal_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  constexpr int kWindow = 11;
  std::vector<std::array<IccPeak, 8>> peak_store(kWindow);
  std::vector<ReferenceObservation> obs(kWindow);

  SimResult r;
  double truth = cfg.truth_start_m;
  double sum2 = 0.0;
  int count = 0;
  const double end = route.end_m() - 0.05;
  while (truth + cfg.step_m <= end) {
    truth += cfg.step_m;
    r.travelled_m += cfg.step_m;
    loc.predict(cfg.step_m * cfg.odometry_scale + cfg.odometry_noise_m * unit(rng));
    // The robot's true relative orientation wanders a few degrees; the
    // orientation filter's estimate of it is passed with 1 deg error.
    const double theta_true = 4.0 * kDeg * std::sin(truth);
    const double theta_est = theta_true + 1.0 * kDeg * unit(rng);
    if (cfg.observe) {
      const auto window = loc.referenceWindow();
      int m = 0;
      for (int ref = window.first; ref <= window.last; ++ref, ++m) {
        auto& peaks = peak_store[static_cast<std::size_t>(m)];
        const double dx = truth - route.referenceDistance(ref);
        peaks[0].shift_columns = -theta_true / kDeg + 0.2 * unit(rng);  // 1 deg per column
        peaks[0].score =
            cfg.score_base +
            cfg.score_height * std::exp(-dx * dx / (2.0 * cfg.score_width_m * cfg.score_width_m)) +
            cfg.score_noise * unit(rng);
        for (int k = 1; k <= cfg.distractors; ++k) {
          peaks[static_cast<std::size_t>(k)].shift_columns = 360.0 * uniform(rng) - 180.0;
          peaks[static_cast<std::size_t>(k)].score = 0.08 + 0.15 * uniform(rng);
        }
        obs[static_cast<std::size_t>(m)] = {
            ref, std::span<const IccPeak>(peaks.data(), static_cast<std::size_t>(1 + cfg.distractors))};
      }
      loc.observe(std::span<const ReferenceObservation>(obs.data(), static_cast<std::size_t>(m)), theta_est);
    }
    const double err = loc.estimate().distance_m - truth;
    if (r.travelled_m >= settle_m) {
      r.max_abs_error_m = std::max(r.max_abs_error_m, std::abs(err));
      sum2 += err * err;
      ++count;
    }
    r.final_error_m = err;
  }
  r.rms_error_m = count > 0 ? std::sqrt(sum2 / count) : 0.0;
  return r;
}

double mean(std::span<const double> p, const MarkovLocaliser& loc) {
  double m = 0.0;
  double s = 0.0;
  for (std::size_t j = 0; j < p.size(); ++j) {
    m += p[j] * loc.stateDistance(static_cast<int>(j));
    s += p[j];
  }
  return m / s;
}

double variance(std::span<const double> p, const MarkovLocaliser& loc) {
  const double mu = mean(p, loc);
  double v = 0.0;
  for (std::size_t j = 0; j < p.size(); ++j) {
    const double d = loc.stateDistance(static_cast<int>(j)) - mu;
    v += p[j] * d * d;
  }
  return v;
}

RouteGeometry straightRoute(double length_m, double spacing_m) {
  std::vector<ReferencePose> refs;
  const int n = static_cast<int>(std::lround(length_m / spacing_m));
  for (int i = 0; i <= n; ++i) refs.push_back({i * spacing_m, i * spacing_m, 0.0, 0.0});
  return RouteGeometry(refs);
}

}  // namespace

TEST(MarkovLocaliser, StartsAtRouteStartWithWindowOfPlusMinusTwoMetres) {
  const RouteGeometry route = straightRoute(10.0, 0.35);
  MarkovLocaliser loc(route);
  EXPECT_EQ(loc.probabilities().size(), 59u);  // 2 * ceil(2 / 0.07) + 1
  const auto e = loc.estimate();
  EXPECT_DOUBLE_EQ(e.distance_m, 0.0);
  EXPECT_DOUBLE_EQ(e.peak_mass, 1.0);
  EXPECT_TRUE(std::isinf(e.peak_ratio));
  EXPECT_EQ(e.bracket.behind, 0);
  const auto w = loc.referenceWindow();
  EXPECT_EQ(w.first, 0);
  EXPECT_EQ(w.last, 10);
}

TEST(MarkovLocaliser, WholeStatePredictionShiftsMeanAndAddsDecidedVariance) {
  const RouteGeometry route = straightRoute(10.0, 0.35);
  MarkovLocaliser loc(route);
  loc.reset(5.04);    // state 72
  loc.predict(0.35);  // exactly 5 states: no interpolation variance
  const double sigma = 0.02 + 0.1 * 0.35;
  EXPECT_NEAR(mean(loc.probabilities(), loc), 5.39, 1e-9);
  EXPECT_NEAR(variance(loc.probabilities(), loc), sigma * sigma, 0.02 * sigma * sigma);
  EXPECT_NEAR(loc.estimate().distance_m, 5.39, 1e-9);
  EXPECT_NEAR(loc.estimate().peak_distance_m, 5.39, 1e-9);
}

TEST(MarkovLocaliser, FractionalShiftInterpolatesAndAddsOnlyRemainingVariance) {
  const RouteGeometry route = straightRoute(10.0, 0.35);
  MarkovLocaliser loc(route);
  loc.reset(5.04);  // rounds to the state at 5.04 m (72 * 0.07)
  // Half a state: the interpolation alone has variance 0.25 states^2, more
  // than sigma^2 = (0.02 + 0.0035)^2, so nothing is added.
  loc.predict(0.035);
  EXPECT_NEAR(mean(loc.probabilities(), loc), 5.075, 1e-9);
  EXPECT_NEAR(variance(loc.probabilities(), loc), 0.25 * 0.07 * 0.07, 1e-9);
  // A second half state: the mean moves on exactly; the variance grows by
  // the second interpolation (0.25 states^2 again, spread on 3 states).
  loc.predict(0.035);
  EXPECT_NEAR(mean(loc.probabilities(), loc), 5.11, 1e-9);
  EXPECT_NEAR(variance(loc.probabilities(), loc), 0.5 * 0.07 * 0.07, 1e-9);
  // A tenth of a state: the interpolation adds f(1-f) = 0.09 states^2, just
  // above sigma^2 = (0.0207 m / 0.07 m)^2 = 0.0874 states^2: nothing more.
  const double before = variance(loc.probabilities(), loc);
  loc.predict(0.007);
  const double sigma = 0.02 + 0.1 * 0.007;
  const double added = std::max(sigma * sigma, 0.1 * 0.9 * 0.07 * 0.07);
  EXPECT_NEAR(variance(loc.probabilities(), loc) - before, added, 1e-4 * added + 1e-12);
  EXPECT_NEAR(mean(loc.probabilities(), loc), 5.117, 1e-9);
}

TEST(MarkovLocaliser, FiveCentimetreStepsDoNotRunFast) {
  // docs/algorithms.md §3: rounding each 5 cm step to a whole 7 cm state ran
  // the estimate 40 % fast. 200 steps of 5 cm must end at 10 m, not 14 m.
  const RouteGeometry route = straightRoute(15.0, 0.35);
  MarkovLocaliser loc(route);
  for (int i = 0; i < 200; ++i) loc.predict(0.05);
  const double est = loc.estimate().distance_m;
  std::printf("pure prediction, 200 x 5 cm: estimate %.4f m (truth 10 m)\n", est);
  // The mean is exact; the estimate (mean within +-0.5 m of the peak) moves
  // by the slight skew that 200 identical interpolation kernels {0.29, 0.71}
  // leave on a posterior that is by now 0.45 m wide.
  EXPECT_NEAR(mean(loc.probabilities(), loc), 10.0, 0.001);
  EXPECT_NEAR(est, 10.0, 0.02);

  // The same with observations along a route with references every 0.35 m.
  SimConfig cfg;
  cfg.step_m = 0.05;
  const SimResult r = simulate(route, cfg);
  std::printf("5 cm steps with observations: max |error| %.3f m, rms %.3f m, final %.3f m over %.1f m\n",
              r.max_abs_error_m, r.rms_error_m, r.final_error_m, r.travelled_m);
  EXPECT_GT(r.travelled_m, 14.0);
  EXPECT_LT(r.max_abs_error_m, 0.15);
  EXPECT_LT(std::abs(r.final_error_m), 0.1);
}

TEST(MarkovLocaliser, EstimateSaturatesAtRouteEnds) {
  const RouteGeometry route = straightRoute(3.0, 0.35);
  MarkovLocaliser loc(route);
  loc.predict(-0.5);  // backwards at the start: mass stays on the first state
  EXPECT_NEAR(loc.estimate().distance_m, 0.0, 1e-12);
  for (int i = 0; i < 100; ++i) loc.predict(0.1);  // 10 m on a 3 m route
  EXPECT_NEAR(route.end_m(), 3.15, 1e-12);
  EXPECT_LE(loc.estimate().distance_m, route.end_m() + 1e-9);
  EXPECT_GT(loc.estimate().distance_m, route.end_m() - 0.1);
  double total = 0.0;
  for (double v : loc.probabilities()) total += v;
  EXPECT_NEAR(total, 1.0, 1e-12);
  const auto w = loc.referenceWindow();
  EXPECT_EQ(w.last, route.referenceCount() - 1);
  EXPECT_EQ(w.count(), 10);  // the route has only 10 references
}

TEST(MarkovLocaliser, ObservationPullsTowardsBestReferenceAndPicksPeakByOrientation) {
  const RouteGeometry route = straightRoute(10.0, 0.35);
  MarkovParams params;
  MarkovLocaliser loc(route, params);
  loc.reset(2.1);
  for (int i = 0; i < 100; ++i) loc.predict(0.0);  // spread the prior: sigma 0.2 m
  // Reference 7 (2.45 m) matches best at theta ~ +3 deg (shift -3 columns);
  // every reference also has a strong peak at theta = -90 deg (shift +90),
  // which must be ignored because theta_delta is estimated at +2 deg.
  std::array<std::array<IccPeak, 2>, 11> peaks{};
  std::array<ReferenceObservation, 11> obs{};
  for (int i = 0; i < 11; ++i) {
    const int ref = 1 + i;  // references 1..11 (0.35 .. 3.85 m)
    const double true_score = ref == 7 ? 0.35 : 0.15;
    peaks[static_cast<std::size_t>(i)][0] = {-3.0, true_score};
    peaks[static_cast<std::size_t>(i)][1] = {90.0, ref == 3 ? 0.9 : 0.5};
    obs[static_cast<std::size_t>(i)] = {ref, peaks[static_cast<std::size_t>(i)]};
  }
  for (int k = 0; k < 30; ++k) ASSERT_TRUE(loc.observe(obs, 2.0 * kDeg));
  const auto e = loc.estimate();
  EXPECT_NEAR(e.peak_distance_m, 2.45, 1e-9);
  EXPECT_NEAR(e.distance_m, 2.45, 0.05);
  EXPECT_EQ(e.bracket.behind + (e.bracket.fraction > 0.5 ? 1 : 0), 7);
  EXPECT_GT(e.peak_mass, 0.6);
  // Had the -90 deg peaks been used, reference 3 (1.05 m) would have won.
}

TEST(MarkovLocaliser, ConfidenceSeesTwoPeaks) {
  const RouteGeometry route = straightRoute(10.0, 0.35);
  MarkovLocaliser loc(route);
  loc.reset(3.5);
  for (int i = 0; i < 30; ++i) loc.predict(0.0);  // broad prior, sigma ~ 0.11 m
  std::array<std::array<IccPeak, 1>, 11> peaks{};
  std::array<ReferenceObservation, 11> obs{};
  for (int i = 0; i < 11; ++i) {
    const int ref = 5 + i;  // 1.75 .. 5.25 m
    // Two equally good matches 0.7 m apart (a repetitive corridor).
    const double s = (ref == 9 || ref == 11) ? 0.35 : 0.1;
    peaks[static_cast<std::size_t>(i)][0] = {0.0, s};
    obs[static_cast<std::size_t>(i)] = {ref, peaks[static_cast<std::size_t>(i)]};
  }
  for (int k = 0; k < 10; ++k) loc.observe(obs, 0.0);
  const auto e = loc.estimate();
  std::printf("bimodal: peak mass %.3f, peak ratio %.3f\n", e.peak_mass, e.peak_ratio);
  EXPECT_LT(e.peak_ratio, 1.5);
  EXPECT_GE(e.peak_ratio, 1.0);
  EXPECT_LT(e.peak_mass, 0.6);
}

TEST(MarkovLocaliser, IgnoresObservationWithoutUsableScores) {
  const RouteGeometry route = straightRoute(10.0, 0.35);
  MarkovLocaliser loc(route);
  loc.reset(2.0);
  loc.predict(0.1);
  const std::vector<double> before(loc.probabilities().begin(), loc.probabilities().end());
  std::array<ReferenceObservation, 2> obs{{{3, {}}, {4, {}}}};
  EXPECT_FALSE(loc.observe(obs, 0.0));
  std::array<ReferenceObservation, 1> bad{{{999, {}}}};
  EXPECT_FALSE(loc.observe(bad, 0.0));
  for (std::size_t j = 0; j < before.size(); ++j) EXPECT_EQ(loc.probabilities()[j], before[j]);
}

struct RouteCase {
  const char* name;
  const std::vector<Segment>* path;
  double spacing_m;
  ReferencePolicy policy;
};

class MarkovClosedLoop : public ::testing::TestWithParam<RouteCase> {};

TEST_P(MarkovClosedLoop, ConvergesFromOffsetStartAndStaysBoundedUnderOdometryBias) {
  const RouteCase c = GetParam();
  const RouteGeometry route(teach(*c.path, spacing(c.spacing_m, c.policy)));
  ASSERT_GT(route.length_m(), 11.0);

  // Convergence: the robot really starts ahead of where the filter believes
  // it is; the observations must pull the estimate onto the truth. The
  // offset is within the span the 11 observed references cover (+-1.75 m
  // with 35 cm references, +-0.35 m with 7 cm ones).
  SimConfig conv;
  conv.truth_start_m = c.spacing_m > 0.2 ? 0.7 : 0.25;
  conv.seed = 7;
  const SimResult rc = simulate(route, conv, 3.0);
  std::printf("%s convergence from %.2f m off: max |error| after 3 m %.3f m, rms %.3f m\n", c.name,
              conv.truth_start_m, rc.max_abs_error_m, rc.rms_error_m);
  EXPECT_LT(rc.max_abs_error_m, 0.12);
  EXPECT_LT(rc.rms_error_m, 0.05);

  for (double scale : {1.0, 1.05, 0.95}) {
    SimConfig cfg;
    cfg.odometry_scale = scale;
    cfg.seed = 3;
    const SimResult r = simulate(route, cfg);
    std::printf("%s odometry x%.2f: max |error| %.3f m, rms %.3f m, final %.3f m over %.1f m\n", c.name,
                scale, r.max_abs_error_m, r.rms_error_m, r.final_error_m, r.travelled_m);
    EXPECT_LT(r.max_abs_error_m, 0.15) << "odometry scale " << scale;
    EXPECT_LT(r.rms_error_m, 0.06) << "odometry scale " << scale;
  }

  // Without observations the same bias must show up in full: proof that the
  // bounded error above is the observations' work.
  SimConfig blind;
  blind.odometry_scale = 1.05;
  blind.observe = false;
  const SimResult rb = simulate(route, blind);
  // (Its estimate reaches the route's end 5 % early and stops there.)
  EXPECT_GT(rb.max_abs_error_m, 0.04 * rb.travelled_m);
}

INSTANTIATE_TEST_SUITE_P(
    Routes, MarkovClosedLoop,
    ::testing::Values(RouteCase{"straight-35cm", &kStraight, 0.35, ReferencePolicy::kMaxSeparation},
                      RouteCase{"straight-7cm", &kStraight, 0.07, ReferencePolicy::kFixedSpacing},
                      RouteCase{"curved-35cm", &kCurved, 0.35, ReferencePolicy::kMaxSeparation},
                      RouteCase{"curved-7cm", &kCurved, 0.07, ReferencePolicy::kFixedSpacing}),
    [](const ::testing::TestParamInfo<RouteCase>& param_info) {
      std::string n = param_info.param.name;
      for (char& ch : n) {
        if (ch == '-') ch = '_';
      }
      return n;
    });

TEST(PerFrame, FiltersAndSteeringDoNotAllocate) {
  const RouteGeometry route(teach(kCurved, spacing(0.35, ReferencePolicy::kMaxSeparation)));
  MarkovLocaliser loc(route);
  vigil::dsp::OrientationKalman kf;
  const vigil::dsp::SteeringController steer;
  std::array<std::array<IccPeak, 3>, 11> peaks{};
  std::array<ReferenceObservation, 11> obs{};
  double truth = 0.0;
  double last_d = 0.0;
  {
    const vigil::test::AllocationScope probe;
    const std::vector<int> v(10, 1);  // the counter does see allocations
    EXPECT_GT(probe.count(), v.size() - v.size());
  }
  double sink = 0.0;
  const vigil::test::AllocationScope scope;
  for (int frame = 0; frame < 300; ++frame) {
    truth += 0.0167;
    loc.predict(0.0167);
    const auto w = loc.referenceWindow();
    int m = 0;
    for (int ref = w.first; ref <= w.last; ++ref, ++m) {
      const double dx = truth - route.referenceDistance(ref);
      auto& pk = peaks[static_cast<std::size_t>(m)];
      pk[0] = {-1.0, 0.12 + 0.2 * std::exp(-dx * dx / 0.18)};
      pk[1] = {40.0, 0.1};
      pk[2] = {-150.0, 0.15};
      obs[static_cast<std::size_t>(m)] = {ref, pk};
    }
    loc.observe(std::span<const ReferenceObservation>(obs.data(), static_cast<std::size_t>(m)),
                kf.theta_rad());
    const auto e = loc.estimate();
    kf.predict(0.0, route.headingChange(last_d, e.distance_m), 0.0167);
    last_d = e.distance_m;
    const std::size_t b = static_cast<std::size_t>(e.bracket.behind - w.first);
    const std::size_t f = static_cast<std::size_t>(e.bracket.front - w.first);
    kf.update(peaks[b], peaks[f], e.bracket.fraction);
    const auto cmd = steer.compute(route, e.distance_m, kf.theta_rad());
    sink += cmd.angular_radps + e.peak_ratio;
  }
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_NEAR(loc.estimate().distance_m, truth, 0.1);
  EXPECT_FALSE(std::isnan(sink));
}
