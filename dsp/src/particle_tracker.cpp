#include "vigil/dsp/particle_tracker.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <numbers>

#include <opencv2/imgproc.hpp>

namespace vigil::dsp {

namespace {

constexpr int kGaussBits = 12;
constexpr std::size_t kGaussSize = std::size_t{1} << kGaussBits;

std::uint64_t splitmix64(std::uint64_t& s) {
  std::uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

std::uint64_t rotl(std::uint64_t x, int k) {
  return (x << k) | (x >> (64 - k));
}

// Inverse of the standard normal CDF: Acklam's rational approximation, then
// one Halley step on erfc (full double precision).
double inverseNormalCdf(double p) {
  static constexpr double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,  -2.759285104469687e+02,
                                 1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static constexpr double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                                 6.680131188771972e+01, -1.328068155288572e+01};
  static constexpr double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                                 -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static constexpr double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                                 3.754408661907416e+00};
  constexpr double p_low = 0.02425;
  double x = 0.0;
  if (p < p_low || p > 1.0 - p_low) {
    const double q = std::sqrt(-2.0 * std::log(p < p_low ? p : 1.0 - p));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
    if (p > 1.0 - p_low) x = -x;
  } else {
    const double q = p - 0.5;
    const double r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
  }
  const double e = 0.5 * std::erfc(-x / std::numbers::sqrt2) - p;
  const double u = e * std::sqrt(2.0 * std::numbers::pi) * std::exp(x * x / 2.0);
  return x - u / (1.0 + x * u / 2.0);
}

}  // namespace

ParticleTracker::ParticleTracker(cv::Size size, ParticleTrackerParams params)
    : size_(size), params_(params), half_(params.window / 2) {
  CV_Assert(size.width >= 1 && size.height >= 1);
  CV_Assert(params_.particles >= 1 && params_.window >= 1 && params_.window % 2 == 1);
  CV_Assert(params_.roulette_fraction >= 0.0 && params_.roulette_fraction <= 1.0);
  // One wrap correction per diffusion step is enough while 3.5 sigma < W.
  CV_Assert(params_.sigma_x_px >= 0.0f && 3.5f * params_.sigma_x_px < static_cast<float>(size.width));
  CV_Assert(params_.sigma_y_px >= 0.0f);
  CV_Assert(params_.tie_share > 0.0f && params_.tie_share <= 1.0f);
  roulette_count_ = static_cast<int>(std::lround(params_.roulette_fraction * params_.particles));
  const auto n = static_cast<std::size_t>(params_.particles);
  x_.resize(n);
  y_.resize(n);
  next_x_.resize(n);
  next_y_.resize(n);
  weight_.resize(n);
  cumulative_.resize(n);
  integral_.create(size.height + 1, size.width + 1, CV_32S);
  // The flat top's grid, relative to the best particle: less than half the
  // width either way (no cell wraps onto another), the whole height.
  tie_reach_x_ = std::max((size.width - 1) / (2 * kTieGridStep), 0);
  tie_reach_y_ = (size.height + kTieGridStep - 1) / kTieGridStep;
  const auto cells =
      static_cast<std::size_t>(2 * tie_reach_x_ + 1) * static_cast<std::size_t>(2 * tie_reach_y_ + 1);
  tie_seen_.assign(cells, 0);
  tie_queue_.resize(cells);

  // Quantiles at the bin centres, rescaled to unit variance (the table's own
  // variance is ~0.996 because it stops at 3.5 sigma).
  gauss_.resize(kGaussSize);
  double var = 0.0;
  for (std::size_t i = 0; i < kGaussSize; ++i) {
    const double z = inverseNormalCdf((static_cast<double>(i) + 0.5) / static_cast<double>(kGaussSize));
    gauss_[i] = static_cast<float>(z);
    var += z * z;
  }
  const auto scale = static_cast<float>(1.0 / std::sqrt(var / static_cast<double>(kGaussSize)));
  for (float& g : gauss_) g *= scale;
  reset(params_.seed);
}

// xoshiro256++ (Blackman and Vigna 2019): fast, 256-bit state, good in all bits.
std::uint64_t ParticleTracker::next() {
  const std::uint64_t result = rotl(rng_[0] + rng_[3], 23) + rng_[0];
  const std::uint64_t t = rng_[1] << 17;
  rng_[2] ^= rng_[0];
  rng_[3] ^= rng_[1];
  rng_[1] ^= rng_[2];
  rng_[0] ^= rng_[3];
  rng_[2] ^= t;
  rng_[3] = rotl(rng_[3], 45);
  return result;
}

float ParticleTracker::uniform01() {
  return static_cast<float>(next() >> 40) * 0x1.0p-24f;
}

float ParticleTracker::wrapX(float x) const {
  const auto w = static_cast<float>(size_.width);
  if (x < 0.0f) x += w;
  if (x >= w) x -= w;
  return x;
}

// x offset folded across the azimuth seam into [-W/2, W/2].
float ParticleTracker::seamOffsetX(float dx) const {
  const auto w = static_cast<float>(size_.width);
  if (dx > 0.5f * w) return dx - w;
  if (dx < -0.5f * w) return dx + w;
  return dx;
}

float ParticleTracker::reflectY(float y) const {
  const auto top = static_cast<float>(size_.height) - 1.0f;
  if (y < 0.0f) y = -y;
  if (y > top) y = 2.0f * top - y;
  return std::clamp(y, 0.0f, top);
}

void ParticleTracker::reset(std::uint64_t seed) {
  std::uint64_t s = seed;
  for (std::uint64_t& r : rng_) r = splitmix64(s);
  for (std::size_t i = 0; i < x_.size(); ++i) {
    x_[i] = wrapX(uniform01() * static_cast<float>(size_.width));
    y_[i] = reflectY(uniform01() * static_cast<float>(size_.height));
  }
  estimate_ = {};
}

// Ties (§7 names "the highest-weight particle"): an object larger than the
// window fills every window inside it alike, so the likelihood has a flat top
// and the heaviest particle is anywhere on it (20-30 px from a near walker's
// centroid at 720 x 128, whose top spans up to 100 x 100 px). The flat top is
// found on the mask itself, not among the particles: the cloud has no
// velocity and covers a fast walker's lagging side more densely. From the
// best particle's pixel, a flood fill on a grid of kTieGridStep px over the
// 4-connected cells whose window sums at least tie_share x the best weight
// (so a blob beside it joins only where a window across the gap is that
// full); its centroid is the middle of the flat top (x across the seam).
// Each cell's window sum is taken once. Returns false for a one-cell top
// (an ordinary peak, the object no larger than the window's slack).
bool ParticleTracker::centreOfFlatTop(int bx, int by, std::uint32_t best_weight, float& cx, float& cy) {
  const auto threshold = static_cast<std::uint32_t>(
      std::ceil(static_cast<double>(best_weight) * static_cast<double>(params_.tie_share)));
  const int w = size_.width;
  const int h = size_.height;
  if (++tie_stamp_ == 0) {  // wrapped: forget every earlier fill
    std::fill(tie_seen_.begin(), tie_seen_.end(), std::uint16_t{0});
    tie_stamp_ = 1;
  }
  const auto cell = [&](int gx, int gy) {
    return static_cast<std::size_t>(gx + tie_reach_x_) * static_cast<std::size_t>(2 * tie_reach_y_ + 1) +
           static_cast<std::size_t>(gy + tie_reach_y_);
  };
  std::size_t head = 0;
  std::size_t tail = 0;
  tie_queue_[tail++] = {0, 0};
  tie_seen_[cell(0, 0)] = tie_stamp_;
  long long sum_gx = 0;
  long long sum_gy = 0;
  while (head < tail) {
    const auto [gx, gy] = tie_queue_[head++];
    sum_gx += gx;
    sum_gy += gy;
    constexpr int kNeighbours[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
    for (const auto& d : kNeighbours) {
      const int nx = gx + d[0];
      const int ny = gy + d[1];
      const int y = by + ny * kTieGridStep;
      if (std::abs(nx) > tie_reach_x_ || y < 0 || y >= h) continue;
      std::uint16_t& seen = tie_seen_[cell(nx, ny)];
      if (seen == tie_stamp_) continue;
      seen = tie_stamp_;
      const int x = ((bx + nx * kTieGridStep) % w + w) % w;
      if (windowSum(x, y) >= threshold)
        tie_queue_[tail++] = {static_cast<std::int16_t>(nx), static_cast<std::int16_t>(ny)};
    }
  }
  if (tail <= 1) return false;
  const auto n = static_cast<double>(tail);
  cx = wrapX(static_cast<float>(bx) + static_cast<float>(kTieGridStep * static_cast<double>(sum_gx) / n));
  cy = reflectY(static_cast<float>(by) + static_cast<float>(kTieGridStep * static_cast<double>(sum_gy) / n));
  return true;
}

// Sum of mask values in the window centred on pixel (cx, cy); the window is
// circular in x (azimuth) and cut at the first and last row.
std::uint32_t ParticleTracker::windowSum(int cx, int cy) const {
  const int w = size_.width;
  const int y0 = std::max(cy - half_, 0);
  const int y1 = std::min(cy + half_ + 1, size_.height);
  const int* top = integral_.ptr<int>(y0);
  const int* bottom = integral_.ptr<int>(y1);
  const auto rect = [&](int x0, int x1) { return bottom[x1] - bottom[x0] - top[x1] + top[x0]; };
  int x0 = cx - half_;
  int x1 = cx + half_ + 1;
  if (x1 - x0 >= w) return static_cast<std::uint32_t>(rect(0, w));
  int sum = 0;
  if (x0 < 0) {
    sum = rect(0, x1) + rect(x0 + w, w);
  } else if (x1 > w) {
    sum = rect(x0, w) + rect(0, x1 - w);
  } else {
    sum = rect(x0, x1);
  }
  return static_cast<std::uint32_t>(sum);
}

const TrackEstimate& ParticleTracker::step(const cv::Mat& mask) {
  CV_Assert(mask.type() == CV_8UC1 && mask.size() == size_);
  const int w = size_.width;
  const int h = size_.height;
  const std::size_t n = x_.size();
  cv::integral(mask, integral_, CV_32S);

  // Weights (§5: "on" pixels in the window), their prefix sums and the
  // heaviest particle (on ties the first; centreOfFlatTop finds the middle).
  std::uint64_t total = 0;
  std::size_t best = 0;
  std::uint32_t best_weight = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const int xi = std::min(static_cast<int>(x_[i]), w - 1);
    const int yi = std::min(static_cast<int>(y_[i]), h - 1);
    const std::uint32_t wi = windowSum(xi, yi);
    weight_[i] = wi;
    total += wi;
    cumulative_[i] = total;
    if (wi > best_weight) {
      best_weight = wi;
      best = i;
    }
  }

  // Where the estimate's window lies: the middle of a flat top, else the
  // best particle (then §7's mean of the particles around it).
  float centre_x = x_[best];
  float centre_y = y_[best];
  const bool flat_top = best_weight > 0 && centreOfFlatTop(std::min(static_cast<int>(x_[best]), w - 1),
                                                           std::min(static_cast<int>(y_[best]), h - 1),
                                                           best_weight, centre_x, centre_y);

  // Roulette wheel (§5), one spin with roulette_count_ evenly spaced
  // pointers. With no weight at all every particle weighs the same.
  const auto m = static_cast<std::size_t>(roulette_count_);
  if (m > 0) {
    const double u0 = static_cast<double>(uniform01());
    if (total > 0) {
      const double step = static_cast<double>(total) / static_cast<double>(m);
      std::size_t j = 0;
      for (std::size_t k = 0; k < m; ++k) {
        const double target = (u0 + static_cast<double>(k)) * step;
        while (static_cast<double>(cumulative_[j]) <= target && j + 1 < n) ++j;
        next_x_[k] = x_[j];
        next_y_[k] = y_[j];
      }
    } else {
      const double step = static_cast<double>(n) / static_cast<double>(m);
      for (std::size_t k = 0; k < m; ++k) {
        const auto j = std::min(static_cast<std::size_t>((u0 + static_cast<double>(k)) * step), n - 1);
        next_x_[k] = x_[j];
        next_y_[k] = y_[j];
      }
    }
  }
  // The rest uniformly over the image (§5: keeps the filter from settling on
  // an inferior solution and finds new anomalies).
  for (std::size_t k = m; k < n; ++k) {
    next_x_[k] = uniform01() * static_cast<float>(w);
    next_y_[k] = uniform01() * static_cast<float>(h);
  }

  // Estimate (§5): mean of the particles in the window centred on the best
  // one, offsets taken across the azimuth seam. Taken on the resampled set
  // (before diffusion): its particles are drawn by weight, so the mean leans
  // to where this frame's anomaly is, not where the last frame's was. On a
  // flat top the likelihood is the same all over it: the estimate is its
  // middle (centreOfFlatTop), the particles' mean would be the cloud's.
  {
    const float bx = centre_x;
    const float by = centre_y;
    const auto half = static_cast<float>(half_) + 0.5f;
    const auto offset = [&](float px, float py, float& dx, float& dy) {
      dx = seamOffsetX(px - bx);
      dy = py - by;
      return std::abs(dx) < half && std::abs(dy) < half;
    };
    std::uint64_t in_weight = 0;
    for (std::size_t i = 0; i < n; ++i) {
      float dx = 0.0f;
      float dy = 0.0f;
      if (offset(x_[i], y_[i], dx, dy)) in_weight += weight_[i];
    }
    double sx = 0.0;
    double sy = 0.0;
    int count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      float dx = 0.0f;
      float dy = 0.0f;
      if (offset(next_x_[i], next_y_[i], dx, dy)) {
        sx += dx;
        sy += dy;
        ++count;
      }
    }
    // The best particle is resampled unless it weighs nothing (empty mask,
    // fraction 0): then the window may be empty and the estimate is the best
    // particle itself.
    const bool mean = !flat_top && count > 0;
    estimate_.x_px = wrapX(bx + (mean ? static_cast<float>(sx / count) : 0.0f));
    estimate_.y_px = reflectY(by + (mean ? static_cast<float>(sy / count) : 0.0f));
    estimate_.particles_in_window = count;
    estimate_.weight_share =
        total > 0 ? static_cast<float>(static_cast<double>(in_weight) / static_cast<double>(total)) : 0.0f;
    const int ex = std::min(static_cast<int>(estimate_.x_px), w - 1);
    const int ey = std::min(static_cast<int>(estimate_.y_px), h - 1);
    estimate_.anomaly_pixels = static_cast<int>(windowSum(ex, ey) / 255U);
  }

  // Gaussian diffusion of every particle: four 12-bit table indices per draw.
  const float sxp = params_.sigma_x_px;
  const float syp = params_.sigma_y_px;
  std::uint64_t bits = 0;
  int left = 0;
  const auto gauss = [&] {
    if (left == 0) {
      bits = next();
      left = 4;
    }
    const float z = gauss_[static_cast<std::size_t>(bits & (kGaussSize - 1))];
    bits >>= 16;
    --left;
    return z;
  };
  for (std::size_t k = 0; k < n; ++k) {
    x_[k] = wrapX(next_x_[k] + sxp * gauss());
    y_[k] = reflectY(next_y_[k] + syp * gauss());
  }
  return estimate_;
}

TrackEvent TrackGate::update(const TrackEstimate& e) {
  const bool pass = passes(e);
  if (!present_) {
    const int window = std::clamp(std::max(params_.confirm_window, params_.confirm_frames), 1, 32);
    const std::uint32_t keep = window == 32 ? ~0U : (1U << static_cast<unsigned>(window)) - 1U;
    passed_ = ((passed_ << 1U) | (pass ? 1U : 0U)) & keep;
    // A frame that fails only lowers the count: acquired on a passing one.
    if (std::popcount(passed_) >= params_.confirm_frames) {
      present_ = true;
      passed_ = 0U;
      run_ = 0;
      return TrackEvent::kAcquired;
    }
    return TrackEvent::kNone;
  }
  run_ = pass ? 0 : run_ + 1;
  if (run_ >= params_.lose_frames) {
    present_ = false;
    run_ = 0;
    return TrackEvent::kLost;
  }
  return TrackEvent::kNone;
}

}  // namespace vigil::dsp
