// The whole per-frame navigation step, and in the same binary the idiomatic
// OpenCV baseline of the same step, at 360x64 and 720x128.
//
//   make bench     (writes build/bench/navigation.json)
//
// Ours (dsp::Navigator::step): fixed-point remap of the colour frame, luma of
// the small panorama, fused integer patch normalisation, row FFTs once per
// frame, multiply-accumulate against precomputed conjugated reference spectra,
// one inverse FFT per reference, peaks, Markov + Kalman + steering.
//
// Baseline (what idiomatic OpenCV code of the paper's pipeline does):
// cvtColor of the whole frame (the paper's grey-then-unwarp order), remap with
// float maps, patch normalisation with copyMakeBorder + boxFilter +
// sqrBoxFilter + element-wise matrix expressions, then per reference
// cv::dft spectra (precomputed) x mulSpectrums(conj) + reduce + idft, the same
// peak finder and the same Markov + Kalman + steering.
#include <benchmark/benchmark.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "vigil/dsp/icc.hpp"
#include "vigil/dsp/markov_localiser.hpp"
#include "vigil/dsp/navigator.hpp"
#include "vigil/dsp/orientation_kalman.hpp"
#include "vigil/dsp/patch_normalise.hpp"
#include "vigil/dsp/remap.hpp"
#include "vigil/dsp/route_model.hpp"
#include "vigil/dsp/steering.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace {

using namespace vigil::dsp;  // NOLINT(google-build-using-namespace): benchmark file

constexpr int kReferences = 40;
constexpr double kSpacingM = 0.35;
constexpr double kStepM = 0.25 / 15.0;  // 0.25 m/s at 15 Hz

// A textured 640x480 mirror frame: what the camera delivers.
cv::Mat syntheticRawFrame(unsigned seed) {
  cv::theRNG().state = seed;
  cv::Mat noise(480, 640, CV_8UC3);
  cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::Mat frame;
  cv::GaussianBlur(noise, frame, cv::Size(0, 0), 2.0);
  cv::normalize(frame, frame, 0, 255, cv::NORM_MINMAX);
  return frame;
}

CatadioptricModel benchMirror() {
  return {.cx_px = 320.0,
          .cy_px = 240.0,
          .r_inner_px = 45.0,
          .r_outer_px = 230.0,
          .elevation_inner_deg = -50.0,
          .elevation_outer_deg = 30.0,
          .radius_poly = {}};
}

PanoramaSpec panoramaSpec(int w, int h) {
  PanoramaSpec s;
  s.width = w;
  s.height = h;
  s.elevation_top_deg = 25.0;
  s.elevation_bottom_deg = -45.0;
  return s;
}

std::vector<ReferencePose> straightRoute() {
  std::vector<ReferencePose> poses;
  for (int i = 0; i < kReferences; ++i) poses.push_back({i * kSpacingM, i * kSpacingM, 0.0, 0.0});
  return poses;
}

// Everything both variants share: route, camera, reference panoramas (the
// live panorama rolled by a few columns and perturbed, so that the filters
// see real peaks).
struct World {
  World(int w, int h)
      : route(straightRoute()),
        unwarper(Unwarper::create(benchMirror(), cv::Size(640, 480), panoramaSpec(w, h)).value()),
        raw(syntheticRawFrame(1)) {
    cv::Mat colour;
    unwarper.unwarp(raw, colour);
    cv::Mat grey;
    cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
    cv::RNG rng(5);
    for (int i = 0; i < kReferences; ++i) {
      const int k = (i % 7) - 3;
      cv::Mat rolled;
      if (k == 0) {
        rolled = grey.clone();
      } else {
        const int kk = (k + w) % w;
        cv::hconcat(grey.colRange(w - kk, w), grey.colRange(0, w - kk), rolled);
      }
      cv::Mat noise(rolled.size(), CV_8UC1);
      rng.fill(noise, cv::RNG::UNIFORM, 0, 12);
      cv::add(rolled, noise, rolled);
      reference_panoramas.push_back(rolled);
    }
  }
  RouteGeometry route;
  Unwarper unwarper;
  cv::Mat raw;
  std::vector<cv::Mat> reference_panoramas;
};

void BM_NavigationStep(benchmark::State& bench) {
  World world(static_cast<int>(bench.range(0)), static_cast<int>(bench.range(1)));
  Navigator nav(world.route, world.unwarper);
  InMemoryReferenceSpectra refs;
  refs.spectra().resize(kReferences);
  for (int i = 0; i < kReferences; ++i)
    nav.computeReferenceSpectrum(world.reference_panoramas[static_cast<std::size_t>(i)],
                                 refs.spectra()[static_cast<std::size_t>(i)]);
  for (auto _ : bench) {
    const NavigationState& s = nav.step(world.raw, {kStepM, 0.0}, refs);
    benchmark::DoNotOptimize(s.angular_radps);
    if (s.end_of_route) nav.reset();
  }
  bench.counters["refs_per_frame"] = nav.state().references_correlated;
}

// The idiomatic OpenCV version of the same step.
class BaselineNavigator {
 public:
  BaselineNavigator(const World& world, int w, int h)
      : world_(world), w_(w), h_(h), markov_(world.route, markovParams(w)), kalman_(kalmanParams(w)) {
    world.unwarper.mapX().copyTo(map_x_);
    world.unwarper.mapY().copyTo(map_y_);
    IccMasks masks;
    mask_ = cv::Mat::zeros(1, w, CV_32F);
    ref_mask_ = cv::Mat::ones(1, w, CV_32F);
    for (int c = 0; c < w; ++c) {
      double az = 360.0 * c / w;
      double from_back = std::abs(az - 180.0);
      double from_front = std::min(az, 360.0 - az);
      const bool strip = from_back <= masks.operator_strip_deg / 2.0;
      if (strip) ref_mask_.at<float>(0, c) = 0.0f;
      if (from_front <= masks.frontal_fov_deg / 2.0 && !strip) mask_.at<float>(0, c) = 1.0f;
    }
    kept_ = cv::countNonZero(mask_);
    for (const cv::Mat& grey : world.reference_panoramas) {
      cv::Mat n = normalise(grey);
      n = n.mul(cv::repeat(ref_mask_, h_, 1));
      cv::Mat spectrum;
      cv::dft(n, spectrum, cv::DFT_ROWS);
      spectra_.push_back(spectrum);
    }
  }

  static MarkovParams markovParams(int w) {
    MarkovParams p;
    p.degrees_per_column = 360.0 / w;
    return p;
  }
  static OrientationKalmanParams kalmanParams(int w) {
    OrientationKalmanParams p;
    p.degrees_per_column = 360.0 / w;
    return p;
  }

  cv::Mat normalise(const cv::Mat& grey8) const {
    cv::Mat f;
    grey8.convertTo(f, CV_32F);
    cv::Mat padded;
    cv::copyMakeBorder(f, padded, 0, 0, 8, 8, cv::BORDER_WRAP);
    cv::Mat mean;
    cv::Mat sq_mean;
    cv::boxFilter(padded, mean, CV_32F, cv::Size(17, 17), cv::Point(-1, -1), true, cv::BORDER_REFLECT);
    cv::sqrBoxFilter(padded, sq_mean, CV_32F, cv::Size(17, 17), cv::Point(-1, -1), true, cv::BORDER_REFLECT);
    cv::Mat var = sq_mean - mean.mul(mean);
    cv::Mat sigma;
    cv::sqrt(cv::max(var, 4.0), sigma);
    cv::Mat out = (padded - mean) / sigma;
    return out.colRange(8, 8 + w_).clone();
  }

  double step() {
    cv::Mat grey_frame;
    cv::cvtColor(world_.raw, grey_frame, cv::COLOR_BGR2GRAY);
    cv::Mat pano;
    cv::remap(grey_frame, pano, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    cv::Mat n = normalise(pano);
    n = n.mul(cv::repeat(mask_, h_, 1));
    cv::Mat meas;
    cv::dft(n, meas, cv::DFT_ROWS);

    const double d_before = markov_.estimate().distance_m;
    markov_.predict(kStepM);
    const ReferenceWindow window = markov_.referenceWindow();
    std::vector<std::array<IccPeak, 8>> peaks(static_cast<std::size_t>(window.count()));
    std::vector<ReferenceObservation> obs;
    for (int r = window.first; r <= window.last; ++r) {
      cv::Mat product;
      cv::mulSpectrums(meas, spectra_[static_cast<std::size_t>(r)], product, cv::DFT_ROWS, true);
      cv::Mat sum;
      cv::reduce(product, sum, 0, cv::REDUCE_SUM);
      cv::Mat lambda;
      cv::idft(sum, lambda, cv::DFT_REAL_OUTPUT | cv::DFT_SCALE);
      lambda /= static_cast<float>(h_ * kept_);
      auto& p = peaks[static_cast<std::size_t>(r - window.first)];
      const std::size_t n_peaks =
          findPeaks(std::span<const float>(lambda.ptr<float>(), static_cast<std::size_t>(w_)), 0.0f, p);
      obs.push_back({r, std::span<const IccPeak>(p.data(), n_peaks)});
    }
    markov_.observe(obs, kalman_.theta_rad());
    const MarkovEstimate e = markov_.estimate();
    kalman_.predict(0.0, world_.route.headingChange(d_before, e.distance_m), kStepM);
    auto peaksOf = [&](int r) {
      const auto& o = obs[static_cast<std::size_t>(std::clamp(r - window.first, 0, window.count() - 1))];
      return o.peaks;
    };
    kalman_.update(peaksOf(e.bracket.behind), peaksOf(e.bracket.front), e.bracket.fraction);
    const SteeringCommand c = steering_.compute(world_.route, e.distance_m, kalman_.theta_rad());
    if (e.distance_m >= world_.route.end_m() - 0.05) {
      markov_.reset();
      kalman_.reset();
    }
    return c.angular_radps;
  }

 private:
  const World& world_;
  int w_;
  int h_;
  cv::Mat map_x_;
  cv::Mat map_y_;
  cv::Mat mask_;
  cv::Mat ref_mask_;
  int kept_ = 0;
  std::vector<cv::Mat> spectra_;
  MarkovLocaliser markov_;
  OrientationKalman kalman_;
  SteeringController steering_;
};

void BM_NavigationStepBaselineOpenCV(benchmark::State& bench) {
  const int w = static_cast<int>(bench.range(0));
  const int h = static_cast<int>(bench.range(1));
  World world(w, h);
  BaselineNavigator nav(world, w, h);
  for (auto _ : bench) benchmark::DoNotOptimize(nav.step());
}

// Stage by stage, for docs/performance.md.
void BM_StageUnwarpLumaTable(benchmark::State& bench) {
  World world(static_cast<int>(bench.range(0)), static_cast<int>(bench.range(1)));
  BilinearRemap table(world.unwarper.mapX(), world.unwarper.mapY(), world.raw.size(), 3);
  cv::Mat grey;
  for (auto _ : bench) {
    table.applyLuma(world.raw, grey);
    benchmark::DoNotOptimize(grey.data);
  }
}

void BM_StageUnwarpCvRemapColourThenGrey(benchmark::State& bench) {
  World world(static_cast<int>(bench.range(0)), static_cast<int>(bench.range(1)));
  cv::Mat pano;
  world.unwarper.unwarp(world.raw, pano);
  cv::Mat grey;
  for (auto _ : bench) {
    world.unwarper.unwarp(world.raw, pano);
    cv::cvtColor(pano, grey, cv::COLOR_BGR2GRAY);
    benchmark::DoNotOptimize(grey.data);
  }
}

void BM_StagePatchNormalise(benchmark::State& bench) {
  World world(static_cast<int>(bench.range(0)), static_cast<int>(bench.range(1)));
  const cv::Mat& grey = world.reference_panoramas[0];
  PatchNormaliser norm(grey.cols, grey.rows);
  cv::Mat out;
  for (auto _ : bench) {
    norm.apply(grey, out);
    benchmark::DoNotOptimize(out.data);
  }
}

void BM_StageIcc11(benchmark::State& bench) {
  World world(static_cast<int>(bench.range(0)), static_cast<int>(bench.range(1)));
  const int w = world.unwarper.spec().width;
  const int h = world.unwarper.spec().height;
  PatchNormaliser norm(w, h);
  Correlator icc(w, h);
  std::vector<ReferenceSpectrum> refs(11);
  cv::Mat n;
  for (std::size_t i = 0; i < refs.size(); ++i) {
    norm.apply(world.reference_panoramas[i], n);
    icc.computeReferenceSpectrum(n, refs[i]);
  }
  norm.apply(world.reference_panoramas[3], n);
  std::vector<float> lambda(static_cast<std::size_t>(w));
  std::array<IccPeak, 8> peaks{};
  for (auto _ : bench) {
    icc.setMeasurement(n);
    for (const auto& r : refs) {
      icc.correlate(r, lambda);
      benchmark::DoNotOptimize(findPeaks(lambda, 0.0f, peaks));
    }
  }
}

void BM_StageIccMeasurementOnly(benchmark::State& bench) {
  World world(static_cast<int>(bench.range(0)), static_cast<int>(bench.range(1)));
  const int w = world.unwarper.spec().width;
  const int h = world.unwarper.spec().height;
  PatchNormaliser norm(w, h);
  Correlator icc(w, h);
  cv::Mat n;
  norm.apply(world.reference_panoramas[3], n);
  for (auto _ : bench) {
    icc.setMeasurement(n);
    benchmark::ClobberMemory();
  }
}

}  // namespace

BENCHMARK(BM_StageIccMeasurementOnly)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NavigationStep)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NavigationStepBaselineOpenCV)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StageUnwarpLumaTable)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StageUnwarpCvRemapColourThenGrey)
    ->Args({360, 64})
    ->Args({720, 128})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StagePatchNormalise)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StageIcc11)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);

int main(int argc, char** argv) {
  // The control task runs on one core and must not wait on OpenCV's worker
  // threads (they are not real-time): single-threaded OpenCV, as in the
  // firmware.
  cv::setNumThreads(1);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
