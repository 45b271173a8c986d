// Sparse LK anomaly detection (paper §4.1) and one particle-filter step
// (paper §5) at 720 x 128 on one core, each against its idiomatic baseline in
// the same run (docs/tracking.md has the figures).
//
//   make bench   (or build/release/tests/bench/bench_anomaly_sparse with the
//                 Makefile's BENCH_ARGS: 5 repetitions, interleaved, medians)
//
// Sparse, ours: grey + wrapped copies, pyramids built into reused vectors and
// handed to LK (3 levels, 21 x 21), the dilation drawn as ellipse runs, one
// fused masked-difference pass. Baseline: what idiomatic OpenCV code does —
// calcOpticalFlowPyrLK on the grey images with OpenCV's defaults (21 x 21,
// maxLevel 3, its own pyramids per call), cv::dilate with an elliptical
// kernel, absdiff + transform + threshold + bitwise_and, fresh Mats.
//
// Particle step, ours: dsp::ParticleTracker::step. Baseline: the same filter
// written with std::mt19937, std::discrete_distribution (built per frame) for
// the roulette wheel and std::normal_distribution for the diffusion.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <random>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "vigil/dsp/anomaly_diff.hpp"
#include "vigil/dsp/anomaly_sparse.hpp"
#include "vigil/dsp/particle_tracker.hpp"

namespace {

using namespace vigil::dsp;  // NOLINT(google-build-using-namespace): benchmark file

constexpr int kW = 720;
constexpr int kH = 128;

cv::Mat texture(int w, int h, unsigned seed) {
  cv::RNG rng(seed);
  cv::Mat noise(h, w, CV_8UC3);
  rng.fill(noise, cv::RNG::UNIFORM, cv::Scalar::all(0), cv::Scalar::all(256));
  cv::Mat out;
  cv::GaussianBlur(noise, out, cv::Size(0, 0), 2.0);
  cv::normalize(out, out, 0, 255, cv::NORM_MINMAX);
  return out;
}

// Reference, and live = reference shifted 2 columns (parallax) with a
// pasted 72 x 48 textured box: every stage has work to do.
struct Pair {
  cv::Mat ref = texture(kW, kH, 1);
  cv::Mat live;
  Pair() {
    live.create(ref.size(), ref.type());
    ref.colRange(0, kW - 2).copyTo(live.colRange(2, kW));
    ref.colRange(kW - 2, kW).copyTo(live.colRange(0, 2));
    texture(72, 48, 99).copyTo(live(cv::Rect(300, 40, 72, 48)));
  }
};

void BM_SparseDetect(benchmark::State& state) {
  const Pair p;
  SparseLkDetector sparse;
  cv::Mat mask;
  sparse.detect(p.live, p.ref, mask);
  for (auto _ : state) {
    sparse.detect(p.live, p.ref, mask);
    benchmark::DoNotOptimize(mask.data);
  }
  state.counters["flagged_px"] = cv::countNonZero(mask);
}

void sparseBaseline(const cv::Mat& live, const cv::Mat& ref, const SparseLkParams& prm, cv::Mat& out) {
  cv::Mat grey_live;
  cv::Mat grey_ref;
  cv::cvtColor(live, grey_live, cv::COLOR_BGR2GRAY);
  cv::cvtColor(ref, grey_ref, cv::COLOR_BGR2GRAY);
  const double sx = static_cast<double>(kW) / prm.grid_cols;
  const double sy = static_cast<double>(kH) / prm.grid_rows;
  std::vector<cv::Point2f> pts;
  for (int j = 0; j < prm.grid_rows; ++j) {
    for (int i = 0; i < prm.grid_cols; ++i) {
      pts.emplace_back(static_cast<float>((i + 0.5) * sx), static_cast<float>((j + 0.5) * sy));
    }
  }
  std::vector<cv::Point2f> next;
  std::vector<std::uint8_t> status;
  std::vector<float> err;
  cv::calcOpticalFlowPyrLK(grey_ref, grey_live, pts, next, status, err);
  cv::Mat points = cv::Mat::zeros(ref.size(), CV_8UC1);
  for (std::size_t k = 0; k < pts.size(); ++k) {
    const cv::Point2f d = next[k] - pts[k];
    if (status[k] == 0 || std::abs(d.y) > prm.max_vertical_px || std::abs(d.x) > prm.max_disparity_px ||
        err[k] > prm.max_residual) {
      points.at<std::uint8_t>(static_cast<int>(pts[k].y), static_cast<int>(pts[k].x)) = 255;
    }
  }
  const cv::Mat kernel = cv::getStructuringElement(
      cv::MORPH_ELLIPSE, cv::Size(2 * static_cast<int>(sx) + 1, 2 * static_cast<int>(sy) + 1));
  cv::Mat region;
  cv::dilate(points, region, kernel);
  cv::Mat diff;
  cv::absdiff(live, ref, diff);
  cv::Mat manhattan;
  cv::transform(diff, manhattan, cv::Matx13f(1.0f, 1.0f, 1.0f));
  cv::Mat above;
  cv::threshold(manhattan, above, prm.diff_threshold, 255, cv::THRESH_BINARY);
  cv::bitwise_and(above, region, out);
}

void BM_SparseBaselineOpenCV(benchmark::State& state) {
  const Pair p;
  const SparseLkParams prm;
  cv::Mat mask;
  for (auto _ : state) {
    sparseBaseline(p.live, p.ref, prm, mask);
    benchmark::DoNotOptimize(mask.data);
  }
  state.counters["flagged_px"] = cv::countNonZero(mask);
}

void BM_DiffDetect(benchmark::State& state) {
  const Pair p;
  DiffDetector diff;
  cv::Mat mask;
  for (auto _ : state) {
    diff.detect(p.live, p.ref, mask);
    benchmark::DoNotOptimize(mask.data);
  }
  state.counters["flagged_px"] = cv::countNonZero(mask);
}

// A 20 x 40 anomaly (a person's width at a few metres) and some specks.
cv::Mat trackingMask() {
  cv::Mat mask = cv::Mat::zeros(kH, kW, CV_8UC1);
  mask(cv::Rect(400, 40, 20, 40)).setTo(255);
  cv::RNG rng(5);
  for (int i = 0; i < 100; ++i) mask.at<std::uint8_t>(rng.uniform(0, kH), rng.uniform(0, kW)) = 255;
  return mask;
}

void BM_ParticleStep(benchmark::State& state) {
  const cv::Mat mask = trackingMask();
  ParticleTracker tracker(cv::Size(kW, kH));
  for (int i = 0; i < 10; ++i) tracker.step(mask);  // locked, as in steady state
  for (auto _ : state) benchmark::DoNotOptimize(tracker.step(mask).x_px);
}

// A near walker: 80 x 100 px, every window inside it full, so the weights
// tie over a flat top of ~60 x 80 px, flood-filled on a 2 px grid to find
// its middle (ParticleTracker::centreOfFlatTop, the default tie_share).
void BM_ParticleStepLargeBlob(benchmark::State& state) {
  cv::Mat mask = trackingMask();
  mask(cv::Rect(300, 14, 80, 100)).setTo(255);
  ParticleTracker tracker(cv::Size(kW, kH), {});
  for (int i = 0; i < 10; ++i) tracker.step(mask);
  for (auto _ : state) benchmark::DoNotOptimize(tracker.step(mask).x_px);
}

// The same filter, the way it is usually written.
class NaiveParticleFilter {
 public:
  NaiveParticleFilter() : x_(1000), y_(1000), rng_(1) {
    std::uniform_real_distribution<float> ux(0.0f, kW);
    std::uniform_real_distribution<float> uy(0.0f, kH);
    for (std::size_t i = 0; i < x_.size(); ++i) {
      x_[i] = ux(rng_);
      y_[i] = uy(rng_);
    }
  }

  float step(const cv::Mat& mask) {
    cv::Mat integral;
    cv::integral(mask, integral, CV_32S);
    std::vector<double> weights(x_.size());
    std::size_t best = 0;
    for (std::size_t i = 0; i < x_.size(); ++i) {
      weights[i] = windowSum(integral, static_cast<int>(x_[i]), static_cast<int>(y_[i])) / 255.0;
      if (weights[i] > weights[best]) best = i;
    }
    double sx = 0.0;
    int count = 0;
    for (std::size_t i = 0; i < x_.size(); ++i) {
      float dx = x_[i] - x_[best];
      if (dx > kW / 2.0f) dx -= kW;
      if (dx < -kW / 2.0f) dx += kW;
      if (std::abs(dx) <= 12.5f && std::abs(y_[i] - y_[best]) <= 12.5f) {
        sx += dx;
        ++count;
      }
    }
    const auto estimate = static_cast<float>(x_[best] + sx / count);
    double total = 0.0;
    for (const double w : weights) total += w;
    if (total == 0.0) std::fill(weights.begin(), weights.end(), 1.0);
    std::discrete_distribution<std::size_t> roulette(weights.begin(), weights.end());
    std::uniform_real_distribution<float> ux(0.0f, kW);
    std::uniform_real_distribution<float> uy(0.0f, kH);
    std::normal_distribution<float> nx(0.0f, 6.0f);
    std::normal_distribution<float> ny(0.0f, 3.0f);
    std::vector<float> xn(x_.size());
    std::vector<float> yn(y_.size());
    for (std::size_t k = 0; k < 960; ++k) {
      const std::size_t j = roulette(rng_);
      xn[k] = x_[j];
      yn[k] = y_[j];
    }
    for (std::size_t k = 960; k < x_.size(); ++k) {
      xn[k] = ux(rng_);
      yn[k] = uy(rng_);
    }
    for (std::size_t k = 0; k < x_.size(); ++k) {
      x_[k] = std::fmod(xn[k] + nx(rng_) + kW, static_cast<float>(kW));
      y_[k] = std::clamp(yn[k] + ny(rng_), 0.0f, kH - 1.0f);
    }
    return estimate;
  }

 private:
  static int windowSum(const cv::Mat& ii, int cx, int cy) {
    int sum = 0;
    const int y0 = std::max(cy - 12, 0);
    const int y1 = std::min(cy + 13, kH);
    for (int x = cx - 12; x <= cx + 12; x += 1) {  // column by column across the seam: the naive way
      const int xx = ((x % kW) + kW) % kW;
      sum += ii.at<int>(y1, xx + 1) - ii.at<int>(y1, xx) - ii.at<int>(y0, xx + 1) + ii.at<int>(y0, xx);
    }
    return sum;
  }

  std::vector<float> x_, y_;
  std::mt19937 rng_;
};

void BM_ParticleStepNaive(benchmark::State& state) {
  const cv::Mat mask = trackingMask();
  NaiveParticleFilter filter;
  for (int i = 0; i < 10; ++i) filter.step(mask);
  for (auto _ : state) benchmark::DoNotOptimize(filter.step(mask));
}

// Part of both steps: the integral image of the mask.
void BM_StageIntegral(benchmark::State& state) {
  const cv::Mat mask = trackingMask();
  cv::Mat integral;
  for (auto _ : state) {
    cv::integral(mask, integral, CV_32S);
    benchmark::DoNotOptimize(integral.data);
  }
}

}  // namespace

BENCHMARK(BM_SparseDetect)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SparseBaselineOpenCV)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DiffDetect)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ParticleStep)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ParticleStepLargeBlob)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ParticleStepNaive)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StageIntegral)->Unit(benchmark::kMicrosecond);

int main(int argc, char** argv) {
  // One core, as the anomaly task runs (docs/performance.md).
  cv::setNumThreads(1);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
