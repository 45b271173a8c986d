// The robust anomaly method (docs/anomaly.md "Robust") at the anomaly
// resolution, 720x128 colour, D = 32 (disparities -32..32), against the
// dense method (paper §4.2) on the same frames in the same run. One thread
// (cv::setNumThreads(1)): the anomaly task has one core's worth of time
// (docs/performance.md). Budget: 8 ms per frame on the development VM.
//
//   build/release/tests/bench/bench_anomaly_robust --benchmark_repetitions=5
//     --benchmark_report_aggregates_only=true      (or make bench)
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "vigil/dsp/anomaly_dense.hpp"
#include "vigil/dsp/anomaly_robust.hpp"

namespace {

constexpr int kWidth = 720;
constexpr int kHeight = 128;
constexpr int kMaxDisparity = 32;

struct Frames {
  cv::Mat reference;
  cv::Mat other_reference;
  cv::Mat live;
};

cv::Mat roll(const cv::Mat& image, int shift) {
  cv::Mat out(image.size(), image.type());
  image.colRange(shift, kWidth).copyTo(out.colRange(0, kWidth - shift));
  image.colRange(0, shift).copyTo(out.colRange(kWidth - shift, kWidth));
  return out;
}

// The frames of bench_anomaly_dense: a textured panorama, the same view from
// a little aside (9 px parallax) with a new object in it, dimmed to 0.7;
// and the next reference along the route (14 px).
const Frames& frames() {
  static const Frames f = [] {
    cv::Mat noise(kHeight, kWidth, CV_8UC3);
    cv::RNG rng(4);
    rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
    Frames out;
    cv::GaussianBlur(noise, out.reference, cv::Size(0, 0), 1.5);
    cv::normalize(out.reference, out.reference, 0, 255, cv::NORM_MINMAX);
    out.other_reference = roll(out.reference, 14);
    out.live = roll(out.reference, 9);
    out.live(cv::Rect(300, 40, 60, 48)).setTo(cv::Scalar(40, 60, 160));
    out.live.convertTo(out.live, CV_8UC3, 0.7);
    return out;
  }();
  return f;
}

enum class Mode {
  kSingle,
  kBracketed,  // the pair's disagreement computed in every call (vigil detect / eval)
  kGiven,      // the disagreement computed once (the firmware: once per pair of references)
};

template <typename Detector, typename Params>
void run(benchmark::State& state, Mode mode) {
  cv::setNumThreads(1);
  Params params;
  params.max_disparity = kMaxDisparity;
  auto detector = Detector::create(params);
  if (!detector) {
    state.SkipWithError(detector.error().message.c_str());
    return;
  }
  const Frames& f = frames();
  cv::Mat mask;
  cv::Mat disagreement;
  detector->referenceDisagreement(f.reference, f.other_reference, disagreement);
  auto once = [&] {
    switch (mode) {
      case Mode::kSingle:
        detector->detect(f.live, f.reference, mask);
        break;
      case Mode::kBracketed:
        detector->detectBracketed(f.live, f.reference, f.other_reference, mask);
        break;
      case Mode::kGiven:
        detector->detectBracketedGiven(f.live, f.reference, f.other_reference, disagreement, mask);
        break;
    }
  };
  once();  // allocates once
  for (auto _ : state) {
    once();
    benchmark::DoNotOptimize(mask.data);
  }
}

void BM_RobustAnomaly(benchmark::State& state) {
  run<vigil::dsp::RobustStereoDetector, vigil::dsp::RobustAnomalyParams>(state, Mode::kSingle);
}
BENCHMARK(BM_RobustAnomaly)->Unit(benchmark::kMillisecond)->UseRealTime();

// Against both bracketing references, their disagreement given: two DP
// passes per frame, as the firmware's anomaly task runs it.
void BM_RobustAnomalyBracketed(benchmark::State& state) {
  run<vigil::dsp::RobustStereoDetector, vigil::dsp::RobustAnomalyParams>(state, Mode::kGiven);
}
BENCHMARK(BM_RobustAnomalyBracketed)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same computing the references' disagreement too: three DP passes (a
// new pair of references in the firmware, every call of vigil detect / eval).
void BM_RobustAnomalyBracketedWithDisagreement(benchmark::State& state) {
  run<vigil::dsp::RobustStereoDetector, vigil::dsp::RobustAnomalyParams>(state, Mode::kBracketed);
}
BENCHMARK(BM_RobustAnomalyBracketedWithDisagreement)->Unit(benchmark::kMillisecond)->UseRealTime();

// The baseline: the dense method on the same frames.
void BM_DenseAnomaly(benchmark::State& state) {
  run<vigil::dsp::DenseStereoDetector, vigil::dsp::DenseAnomalyParams>(state, Mode::kSingle);
}
BENCHMARK(BM_DenseAnomaly)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
