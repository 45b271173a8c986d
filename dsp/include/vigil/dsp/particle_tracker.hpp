#pragma once
// Anomaly tracking with a particle filter (paper §5; docs/algorithms.md §7).
// N particles, state (x, y) in panorama pixels, x wrapping in azimuth. Each
// frame: weight = anomaly pixels in the window around the particle (integral
// image); estimate = mean of the particles in the window centred on the
// heaviest one; resample a fraction by roulette wheel (prob. ~ weight), put the
// rest uniformly at random; diffuse every particle with Gaussian noise.
// TrackGate turns the estimates into "track present" / "track lost".
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <opencv2/core.hpp>

namespace vigil::dsp {

struct ParticleTrackerParams {
  int particles = 1000;             // paper §5
  int window = 25;                  // weight and estimate window side, odd (paper §5)
  double roulette_fraction = 0.96;  // resampled by weight; the rest uniform (paper §5)
  // Diffusion, standard deviation per frame (the paper's "noise factor";
  // decided). The state has no velocity, so the cloud lags a moving anomaly
  // until diffusion outruns it: a 20 x 20 blob at 3 px per frame (a person at
  // 3 m walking 1 m/s, 720 px, 15 Hz) is followed with a mean error of
  // 9.4 / 6.7 / 3.6 / 1.9 px at sigma_x 2 / 3 / 5 / 8 (weight share in the
  // window >= 0.24 / 0.53 / 0.76 / 0.80). 6 x 3 is the compromise.
  float sigma_x_px = 6.0f;
  float sigma_y_px = 3.0f;
  // Ties for the heaviest particle (§7 names "the highest-weight particle"):
  // an object larger than the window fills every window inside it alike,
  // and the heaviest particle is anywhere on it (20-30 px from a near
  // walker's centroid at 720 x 128). The windows summing at least this share
  // of the best weight, connected to the best particle's, are the flat top;
  // the estimate is its middle (centreOfFlatTop). Person error in vigil sim,
  // seeds 1-3, lab / corridor / office (docs/anomaly.md "The middle of the
  // flat top"): 1.0 11.0-11.8 / 6.3-6.9 / 7.1-7.7 px, 0.9 7.1-7.5 / 1.9-2.0 /
  // 5.5-6.3, 0.8 5.2-5.4 / 1.3-1.5 / 4.5-5.1, 0.7 4.5 / 1.2-1.4 / 4.3-4.7,
  // 0.6 4.0-4.2 / 1.1-1.4 / 4.5 with the walker alarming twice in the lab.
  // 0.8: both neighbours alarm right.
  float tie_share = 0.8f;
  std::uint64_t seed = 1;  // same seed and masks: same particles and estimates
};

struct TrackEstimate {
  float x_px = 0.0f;          // column in [0, width): azimuth 360 deg * x / width
  float y_px = 0.0f;          // row in [0, height)
  float weight_share = 0.0f;  // weight of the particles in the window / all weight, 0..1 (0 on an empty mask)
  int anomaly_pixels = 0;     // mask pixels in the window centred on (x, y)
  int particles_in_window = 0;
};

// Resampling: the roulette wheel is spun once with evenly spaced pointers
// (systematic / stochastic universal sampling, Baker 1987): each particle is
// drawn in proportion to its weight as with independent spins, in O(N) on the
// cumulative weights and with less sampling noise. Diffusion draws from a
// 4096-entry inverse-normal-CDF table (unit variance, |z| <= 3.5) indexed by a
// xoshiro256++ generator: no std::normal_distribution, bit-identical results
// across standard libraries.
class ParticleTracker {
 public:
  // Allocates everything; step() allocates nothing. Throws cv::Exception on
  // invalid parameters (particles < 1, even window, fraction outside [0, 1]).
  ParticleTracker(cv::Size size, ParticleTrackerParams params = {});

  cv::Size size() const { return size_; }
  const ParticleTrackerParams& params() const { return params_; }

  // mask: CV_8UC1 of size(), 0 or 255 (AnomalyDetector's output; other
  // non-zero values weigh proportionally). Returns the estimate of this frame;
  // the particles are then resampled and diffused for the next one. Throws
  // cv::Exception on a mask of the wrong size or type.
  const TrackEstimate& step(const cv::Mat& mask);
  const TrackEstimate& estimate() const { return estimate_; }

  // Back to the uniform start, with the generator reseeded.
  void reset(std::uint64_t seed);

  // The particles (after the last resampling and diffusion).
  std::span<const float> xs() const { return x_; }
  std::span<const float> ys() const { return y_; }

 private:
  std::uint64_t next();
  float uniform01();
  std::uint32_t windowSum(int cx, int cy) const;
  float wrapX(float x) const;
  float seamOffsetX(float dx) const;
  float reflectY(float y) const;
  bool centreOfFlatTop(int bx, int by, std::uint32_t best_weight, float& cx, float& cy);
  static constexpr int kTieGridStep = 2;  // px between the flat top's cells

  cv::Size size_;
  ParticleTrackerParams params_;
  int half_;
  int roulette_count_;
  std::array<std::uint64_t, 4> rng_{};
  std::vector<float> x_, y_, next_x_, next_y_;
  std::vector<std::uint32_t> weight_;      // window sums of mask values (255 per pixel)
  std::vector<std::uint64_t> cumulative_;  // prefix sums of weight_
  std::vector<float> gauss_;               // inverse normal CDF table
  cv::Mat integral_;                       // CV_32S, (H + 1) x (W + 1)
  // The flat top's flood fill (centreOfFlatTop): cells relative to the best
  // particle, |gx| <= tie_reach_x_, |gy| <= tie_reach_y_; seen when the stamp
  // matches this fill's.
  int tie_reach_x_ = 0;
  int tie_reach_y_ = 0;
  std::vector<std::uint16_t> tie_seen_;
  std::uint16_t tie_stamp_ = 0;
  std::vector<std::array<std::int16_t, 2>> tie_queue_;
  TrackEstimate estimate_;
};

struct TrackGateParams {
  // "Clear majority" (docs/algorithms.md §7, decided): more than this share of
  // the particle weight in the estimate's window. 0.6 rather than 0.5: two
  // blobs of equal size split the weight and must not pass.
  float min_weight_share = 0.6f;
  int min_anomaly_pixels = 30;  // in the 25 x 25 window (~5 % of it): not a speck
  // An object larger than the window spreads the particles' weight over
  // itself, so no window holds a majority (measured: a 70 x 70 px object in
  // the raw image, ~3900 px in the panorama, gave a share of 0.31). A window
  // this full of anomaly pixels (72 % of 25 x 25) passes whatever the share:
  // specks and thin edges never fill it. 450 rather than 80 % (500): corridor
  // seed 6's near walker held 497 and locked 1.2 s later (docs/anomaly.md).
  int saturated_window_pixels = 450;
  int confirm_frames = 3;  // passing frames before a track is reported ...
  // ... among the last confirm_window frames (M of N, as a radar's track
  // confirmation: a far, thin walker's blob comes and goes frame to frame;
  // 3 of 5 locked lab seed 1's walker 0.13 s sooner than 3 in a row, with no
  // alarm more in 48 patrols, docs/anomaly.md). A window no longer than
  // confirm_frames asks for them in a row. At most 32.
  int confirm_window = 5;
  int lose_frames = 5;  // consecutive failing frames before it is lost
};

enum class TrackEvent : std::uint8_t { kNone, kAcquired, kLost };

// Hysteresis on the estimates: present once confirm_frames of the last
// confirm_window frames passed, lost after lose_frames failing frames in a
// row.
class TrackGate {
 public:
  explicit TrackGate(TrackGateParams params = {}) : params_(params) {}
  bool passes(const TrackEstimate& e) const {
    return e.anomaly_pixels >= params_.min_anomaly_pixels &&
           (e.weight_share > params_.min_weight_share || e.anomaly_pixels >= params_.saturated_window_pixels);
  }
  TrackEvent update(const TrackEstimate& e);
  bool present() const { return present_; }
  void reset() { *this = TrackGate(params_); }

 private:
  TrackGateParams params_;
  int run_ = 0;                // present: consecutive failing frames
  std::uint32_t passed_ = 0U;  // absent: bit k set if the frame k frames ago passed
  bool present_ = false;
};

}  // namespace vigil::dsp
