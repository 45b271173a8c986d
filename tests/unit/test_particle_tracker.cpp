// Particle-filter anomaly tracking (paper §5; docs/algorithms.md §7) and the
// track gate.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "allocation_counter.hpp"
#include "vigil/dsp/particle_tracker.hpp"

namespace {

using namespace vigil::dsp;  // NOLINT(google-build-using-namespace)

constexpr int kW = 720;
constexpr int kH = 128;

// A filled square blob of side `side` centred on (cx, cy), wrapping in x.
void drawBlob(cv::Mat& mask, float cx, float cy, int side) {
  mask.setTo(0);
  const int x0 = static_cast<int>(std::lround(cx)) - side / 2;
  const int y0 = static_cast<int>(std::lround(cy)) - side / 2;
  for (int y = std::max(y0, 0); y < std::min(y0 + side, mask.rows); ++y) {
    for (int x = x0; x < x0 + side; ++x)
      mask.at<std::uint8_t>(y, ((x % mask.cols) + mask.cols) % mask.cols) = 255;
  }
}

// Azimuth-aware distance in pixels.
double wrappedDistance(double x0, double y0, double x1, double y1, int w) {
  double dx = std::fmod(std::abs(x0 - x1), w);
  dx = std::min(dx, w - dx);
  return std::hypot(dx, y0 - y1);
}

struct TrackRun {
  int acquired_at = -1;
  double max_error = 0.0;  // from frame `settle` on
  double mean_error = 0.0;
};

// Blob moving (vx, vy) px per frame; error measured from frame `settle` on.
TrackRun track(float x0, float y0, float vx, float vy, int frames, int side, std::uint64_t seed,
               int settle = 6) {
  ParticleTracker tracker(cv::Size(kW, kH), {.seed = seed});
  TrackGate gate;
  cv::Mat mask(kH, kW, CV_8UC1);
  TrackRun run;
  for (int f = 0; f < frames; ++f) {
    float cx = std::fmod(x0 + vx * static_cast<float>(f), static_cast<float>(kW));
    if (cx < 0) cx += kW;
    const float cy = y0 + vy * static_cast<float>(f);
    drawBlob(mask, cx, cy, side);
    const TrackEstimate& e = tracker.step(mask);
    if (gate.update(e) == TrackEvent::kAcquired && run.acquired_at < 0) run.acquired_at = f;
    if (f >= settle) {
      const double d = wrappedDistance(e.x_px, e.y_px, cx, cy, kW);
      run.max_error = std::max(run.max_error, d);
      run.mean_error += d / (frames - settle);
      EXPECT_TRUE(gate.present()) << "frame " << f << " share " << e.weight_share << " pixels "
                                  << e.anomaly_pixels;
    }
  }
  return run;
}

TEST(ParticleTracker, TracksAMovingBlobWithinAFewPixels) {
  // 3 px per frame: a person at 3 m walking 1 m/s (720 px, 15 Hz). The filter
  // has no velocity: it lags by ~3 px (see sigma_x_px).
  for (const std::uint64_t seed : {1ULL, 2ULL, 3ULL, 4ULL}) {
    const TrackRun run = track(200.0f, 30.0f, 3.0f, 1.0f, 60, 20, seed);
    EXPECT_LT(run.mean_error, 4.5) << "seed " << seed;
    EXPECT_LT(run.max_error, 6.0) << "seed " << seed;
    EXPECT_GE(run.acquired_at, 0);
    EXPECT_LE(run.acquired_at, 4) << "seed " << seed;  // confirm_frames = 3: locked from frame 1 or 2
  }
}

TEST(ParticleTracker, TracksASlowBlobClosely) {
  for (const std::uint64_t seed : {5ULL, 6ULL}) {
    const TrackRun run = track(500.0f, 80.0f, -1.0f, 0.0f, 60, 20, seed);
    EXPECT_LT(run.mean_error, 2.5) << "seed " << seed;
    EXPECT_LT(run.max_error, 4.0) << "seed " << seed;
  }
}

TEST(ParticleTracker, FollowsTheBlobAcrossTheAzimuthSeam) {
  // From x = 690 rightwards through x = 0 / W, and back leftwards.
  for (const float vx : {3.0f, -3.0f}) {
    const TrackRun run = track(vx > 0 ? 690.0f : 30.0f, 64.0f, vx, 0.0f, 40, 20, 5);
    EXPECT_LT(run.mean_error, 4.5) << "vx " << vx;
    EXPECT_LT(run.max_error, 6.0) << "vx " << vx;
    EXPECT_LE(run.acquired_at, 4);
  }
}

TEST(ParticleTracker, BlobAtTheSeamFromTheFirstFrame) {
  const TrackRun run = track(0.0f, 64.0f, 0.0f, 0.0f, 30, 20, 6);
  EXPECT_LT(run.mean_error, 1.5);
  EXPECT_LT(run.max_error, 3.0);
}

TEST(ParticleTracker, ABlobLargerThanTheWindowIsEstimatedAtItsCentre) {
  // 70 x 70: every window inside it is full and the weights tie over a 45 x 45
  // region; the estimate must still sit in its middle, not wherever the first
  // full window is (a near walker; centreOfFlatTop). Measured (printed) at
  // the default tie_share 0.8: still 0.87-0.90 px, moving 2 px per frame
  // 0.76-0.97 px, 10 px per frame (a near walker crossing) 0.84-0.90 px; with
  // the tie broken among the particles instead (the cloud's middle, which
  // lags) 1.2-2.7 / 7.9-8.6 px.
  for (const std::uint64_t seed : {1ULL, 2ULL, 3ULL}) {
    const TrackRun still = track(300.0f, 64.0f, 0.0f, 0.0f, 40, 70, seed);
    const TrackRun moving = track(300.0f, 64.0f, 2.0f, 0.0f, 40, 70, seed);
    const TrackRun fast = track(300.0f, 64.0f, 10.0f, 0.0f, 40, 70, seed);
    std::printf("70x70 blob, seed %llu: still %.2f px, moving 2 px/frame %.2f px, 10 px/frame %.2f px\n",
                static_cast<unsigned long long>(seed), still.mean_error, moving.mean_error, fast.mean_error);
    EXPECT_LT(still.mean_error, 2.0) << "seed " << seed;
    EXPECT_LT(moving.mean_error, 2.5) << "seed " << seed;
    EXPECT_LT(fast.mean_error, 3.0) << "seed " << seed;
  }
}

TEST(ParticleTracker, TheFlatTopOfOneBlobDoesNotReachAcrossAGapToTheNext) {
  // Two 60 x 60 blobs 20 px apart: a window across the gap is less than half
  // full, so the tie stays on one blob and the estimate at its centre, not
  // in the gap between them.
  for (const std::uint64_t seed : {1ULL, 2ULL, 3ULL}) {
    ParticleTracker tracker(cv::Size(kW, kH), {.seed = seed});
    cv::Mat mask = cv::Mat::zeros(kH, kW, CV_8UC1);
    mask(cv::Rect(200, 34, 60, 60)).setTo(255);
    mask(cv::Rect(280, 34, 60, 60)).setTo(255);
    for (int f = 0; f < 30; ++f) {
      const TrackEstimate& e = tracker.step(mask);
      if (f < 6) continue;
      const double to_left = std::hypot(e.x_px - 229.5, e.y_px - 63.5);
      const double to_right = std::hypot(e.x_px - 309.5, e.y_px - 63.5);
      EXPECT_LT(std::min(to_left, to_right), 3.0) << "seed " << seed << " frame " << f << " at " << e.x_px;
    }
  }
}

TEST(ParticleTracker, NoTrackOnEmptyMasks) {
  ParticleTracker tracker(cv::Size(kW, kH), {.seed = 11});
  TrackGate gate;
  const cv::Mat empty = cv::Mat::zeros(kH, kW, CV_8UC1);
  for (int f = 0; f < 1000; ++f) {
    const TrackEstimate& e = tracker.step(empty);
    ASSERT_EQ(e.weight_share, 0.0f);
    ASSERT_EQ(e.anomaly_pixels, 0);
    ASSERT_EQ(gate.update(e), TrackEvent::kNone);
  }
  EXPECT_FALSE(gate.present());
  // The cloud stays spread over the image (the 4 % uniform refill and the
  // diffusion): mean near the centre, wide in x.
  double sx = 0.0;
  for (const float x : tracker.xs()) sx += x;
  EXPECT_NEAR(sx / 1000.0, kW / 2.0, 60.0);
}

TEST(ParticleTracker, NoTrackOnScatteredSpecks) {
  // Isolated noise pixels (a noisy detector): never a clear majority.
  ParticleTracker tracker(cv::Size(kW, kH), {.seed = 12});
  TrackGate gate;
  cv::Mat mask(kH, kW, CV_8UC1);
  cv::RNG rng(3);
  for (int f = 0; f < 300; ++f) {
    mask.setTo(0);
    for (int i = 0; i < 200; ++i) mask.at<std::uint8_t>(rng.uniform(0, kH), rng.uniform(0, kW)) = 255;
    gate.update(tracker.step(mask));
    ASSERT_FALSE(gate.present()) << "frame " << f;
  }
}

TEST(ParticleTracker, LosesTheTrackWhenTheBlobDisappears) {
  ParticleTracker tracker(cv::Size(kW, kH), {.seed = 13});
  TrackGate gate;
  cv::Mat mask(kH, kW, CV_8UC1);
  drawBlob(mask, 400.0f, 60.0f, 24);
  for (int f = 0; f < 10; ++f) gate.update(tracker.step(mask));
  ASSERT_TRUE(gate.present());
  mask.setTo(0);
  int lost_at = -1;
  for (int f = 0; f < 10 && lost_at < 0; ++f) {
    if (gate.update(tracker.step(mask)) == TrackEvent::kLost) lost_at = f;
  }
  EXPECT_EQ(lost_at, 4);  // lose_frames = 5
  EXPECT_FALSE(gate.present());
}

TEST(ParticleTracker, DeterministicForASeed) {
  cv::Mat mask(kH, kW, CV_8UC1);
  const auto run = [&](std::uint64_t seed) {
    ParticleTracker tracker(cv::Size(kW, kH), {.seed = seed});
    std::vector<float> trace;
    for (int f = 0; f < 30; ++f) {
      drawBlob(mask, 100.0f + 2.0f * static_cast<float>(f), 60.0f, 20);
      const TrackEstimate& e = tracker.step(mask);
      trace.push_back(e.x_px);
      trace.push_back(e.y_px);
    }
    trace.insert(trace.end(), tracker.xs().begin(), tracker.xs().end());
    trace.insert(trace.end(), tracker.ys().begin(), tracker.ys().end());
    return trace;
  };
  EXPECT_EQ(run(42), run(42));
  EXPECT_NE(run(42), run(43));
  // reset() with the same seed replays the run.
  ParticleTracker a(cv::Size(kW, kH), {.seed = 7});
  drawBlob(mask, 300.0f, 60.0f, 20);
  const std::vector<float> first(a.xs().begin(), a.xs().end());
  a.step(mask);
  a.reset(7);
  EXPECT_EQ(std::vector<float>(a.xs().begin(), a.xs().end()), first);
}

TEST(ParticleTracker, DiffusionIsGaussianWithTheGivenSigma) {
  // All particles resampled (fraction 1) on an empty mask: each one is kept in
  // place by the even roulette, so the step is pure diffusion.
  ParticleTracker tracker(cv::Size(kW, kH),
                          {.particles = 20000, .roulette_fraction = 1.0, .sigma_x_px = 5.0f});
  const std::vector<float> before(tracker.xs().begin(), tracker.xs().end());
  tracker.step(cv::Mat::zeros(kH, kW, CV_8UC1));
  double s = 0.0;
  double s2 = 0.0;
  double s4 = 0.0;
  for (std::size_t i = 0; i < before.size(); ++i) {
    double d = tracker.xs()[i] - before[i];
    if (d > kW / 2.0) d -= kW;
    if (d < -kW / 2.0) d += kW;
    s += d;
    s2 += d * d;
    s4 += d * d * d * d;
  }
  const double n = static_cast<double>(before.size());
  const double var = s2 / n - (s / n) * (s / n);
  EXPECT_NEAR(s / n, 0.0, 0.1);
  EXPECT_NEAR(std::sqrt(var), 5.0, 0.1);
  EXPECT_NEAR(s4 / n / (var * var), 3.0, 0.15);  // kurtosis of a normal
}

TEST(ParticleTracker, NoAllocationPerStep) {
  ParticleTracker tracker(cv::Size(kW, kH), {.seed = 3});
  cv::Mat mask(kH, kW, CV_8UC1);
  drawBlob(mask, 10.0f, 60.0f, 20);
  tracker.step(mask);
  TrackGate gate;
  vigil::test::AllocationScope scope;
  for (int f = 0; f < 50; ++f) gate.update(tracker.step(mask));
  EXPECT_EQ(scope.count(), 0U);
}

TEST(ParticleTracker, WrongMaskThrows) {
  ParticleTracker tracker(cv::Size(kW, kH));
  EXPECT_THROW(tracker.step(cv::Mat::zeros(kH, kW - 1, CV_8UC1)), cv::Exception);
  EXPECT_THROW(tracker.step(cv::Mat::zeros(kH, kW, CV_8UC3)), cv::Exception);
}

TEST(TrackGate, ConfirmsAfterKFramesAndLosesAfterL) {
  TrackGate gate({.min_weight_share = 0.6f,
                  .min_anomaly_pixels = 30,
                  .confirm_frames = 3,
                  .confirm_window = 3,  // in a row
                  .lose_frames = 2});
  const TrackEstimate good{
      .x_px = 1, .y_px = 1, .weight_share = 0.8f, .anomaly_pixels = 100, .particles_in_window = 10};
  TrackEstimate weak = good;
  weak.weight_share = 0.5f;
  TrackEstimate small = good;
  small.anomaly_pixels = 29;
  EXPECT_EQ(gate.update(good), TrackEvent::kNone);
  EXPECT_EQ(gate.update(good), TrackEvent::kNone);
  EXPECT_EQ(gate.update(weak), TrackEvent::kNone);  // the run is broken
  EXPECT_EQ(gate.update(good), TrackEvent::kNone);
  EXPECT_EQ(gate.update(good), TrackEvent::kNone);
  EXPECT_EQ(gate.update(good), TrackEvent::kAcquired);
  EXPECT_TRUE(gate.present());
  EXPECT_EQ(gate.update(small), TrackEvent::kNone);
  EXPECT_EQ(gate.update(good), TrackEvent::kNone);  // one bad frame is forgiven
  EXPECT_EQ(gate.update(small), TrackEvent::kNone);
  EXPECT_EQ(gate.update(weak), TrackEvent::kLost);
  EXPECT_FALSE(gate.present());
}

TEST(TrackGate, ConfirmsMOfTheLastNFrames) {
  // A far walker's blob comes and goes: 3 passing frames among the last 5.
  TrackGate gate({.min_weight_share = 0.6f,
                  .min_anomaly_pixels = 30,
                  .confirm_frames = 3,
                  .confirm_window = 5,
                  .lose_frames = 2});
  const TrackEstimate good{
      .x_px = 1, .y_px = 1, .weight_share = 0.8f, .anomaly_pixels = 100, .particles_in_window = 10};
  TrackEstimate none = good;
  none.anomaly_pixels = 0;
  for (const TrackEstimate& e : {good, none, none, none, good, none, good})
    EXPECT_EQ(gate.update(e), TrackEvent::kNone);       // at most 2 of the last 5: the first fell out
  EXPECT_EQ(gate.update(good), TrackEvent::kAcquired);  // none, good, none, good, good
  EXPECT_TRUE(gate.present());
  EXPECT_EQ(gate.update(none), TrackEvent::kNone);
  EXPECT_EQ(gate.update(none), TrackEvent::kLost);  // losing is still frames in a row
  // Once lost the count starts again: the frames before it do not count.
  EXPECT_EQ(gate.update(good), TrackEvent::kNone);
  EXPECT_EQ(gate.update(good), TrackEvent::kNone);
  EXPECT_EQ(gate.update(good), TrackEvent::kAcquired);

  // A window shorter than the count is the count: in a row.
  TrackGate in_a_row({.confirm_frames = 2, .confirm_window = 1});
  EXPECT_EQ(in_a_row.update(good), TrackEvent::kNone);
  EXPECT_EQ(in_a_row.update(good), TrackEvent::kAcquired);
}

}  // namespace
