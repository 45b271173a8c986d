// The dense anomaly method (paper §4.2) at the anomaly resolution, 720x128
// colour, D = 32 (disparities -32..32), against cv::StereoSGBM over the same
// range in the same run. One thread (cv::setNumThreads(1)): the anomaly task
// has one core's worth of time (docs/performance.md).
//
//   build/release/tests/bench/bench_anomaly_dense --benchmark_repetitions=5
//     --benchmark_report_aggregates_only=true      (one line; or make bench)
//
// SGBM needs a multiple of 16 disparities: min -32, 64 of them (-32..31),
// one fewer than ours. Its block size 3 is the cheapest it offers that is
// not a single pixel.
#include <benchmark/benchmark.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "vigil/dsp/anomaly_dense.hpp"

namespace {

constexpr int kWidth = 720;
constexpr int kHeight = 128;
constexpr int kMaxDisparity = 32;

struct Frames {
  cv::Mat reference;
  cv::Mat live;
};

// A textured panorama and the same view from a little aside (9 px parallax)
// with a new object in it.
const Frames& frames() {
  static const Frames f = [] {
    cv::Mat noise(kHeight, kWidth, CV_8UC3);
    cv::RNG rng(4);
    rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
    Frames out;
    cv::GaussianBlur(noise, out.reference, cv::Size(0, 0), 1.5);
    cv::normalize(out.reference, out.reference, 0, 255, cv::NORM_MINMAX);
    out.live = cv::Mat(out.reference.size(), out.reference.type());
    out.reference.colRange(9, kWidth).copyTo(out.live.colRange(0, kWidth - 9));
    out.reference.colRange(0, 9).copyTo(out.live.colRange(kWidth - 9, kWidth));
    out.live(cv::Rect(300, 40, 60, 48)).setTo(cv::Scalar(40, 60, 160));
    return out;
  }();
  return f;
}

void BM_DenseAnomaly(benchmark::State& state) {
  cv::setNumThreads(1);
  vigil::dsp::DenseAnomalyParams params;
  params.max_disparity = kMaxDisparity;
  auto detector = vigil::dsp::DenseStereoDetector::create(params);
  if (!detector) {
    state.SkipWithError(detector.error().message.c_str());
    return;
  }
  cv::Mat mask;
  detector->detect(frames().live, frames().reference, mask);  // allocates once
  for (auto _ : state) {
    detector->detect(frames().live, frames().reference, mask);
    benchmark::DoNotOptimize(mask.data);
  }
}
BENCHMARK(BM_DenseAnomaly)->Unit(benchmark::kMillisecond)->UseRealTime();

// The DP stereo alone (the opening and the colour check excluded).
void BM_DpStereo(benchmark::State& state) {
  cv::setNumThreads(1);
  vigil::dsp::DpStereoParams params;
  params.min_disparity = -kMaxDisparity;
  params.max_disparity = kMaxDisparity;
  auto stereo = vigil::dsp::DpStereo::create(params);
  cv::Mat disparity;
  cv::Mat occluded;
  stereo->compute(frames().reference, frames().live, disparity, occluded);
  for (auto _ : state) {
    stereo->compute(frames().reference, frames().live, disparity, occluded);
    benchmark::DoNotOptimize(disparity.data);
  }
}
BENCHMARK(BM_DpStereo)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_StereoSGBM(benchmark::State& state) {
  cv::setNumThreads(1);
  auto sgbm = cv::StereoSGBM::create(-kMaxDisparity, 2 * kMaxDisparity, 3);
  cv::Mat disparity;
  sgbm->compute(frames().reference, frames().live, disparity);
  for (auto _ : state) {
    sgbm->compute(frames().reference, frames().live, disparity);
    benchmark::DoNotOptimize(disparity.data);
  }
}
BENCHMARK(BM_StereoSGBM)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
