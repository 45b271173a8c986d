#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <iostream>
#include <numbers>
#include <random>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test_data.hpp"
#include "vigil/dsp/icc.hpp"
#include "vigil/dsp/panorama_matcher.hpp"

using vigil::dsp::IccMasks;
using vigil::dsp::IccPeak;

namespace {

// numpy's np.roll(img, k, axis=1): out[:, u] = img[:, u - k].
cv::Mat roll(const cv::Mat& img, int k) {
  const int w = img.cols;
  k = ((k % w) + w) % w;
  if (k == 0) return img.clone();
  cv::Mat out;
  cv::hconcat(img.colRange(w - k, w), img.colRange(0, w - k), out);
  return out;
}

// Exact circular sub-column shift of every row (Fourier shift theorem):
// out(u) = img(u - shift).
cv::Mat fractionalRoll(const cv::Mat& grey8, double shift) {
  cv::Mat f;
  grey8.convertTo(f, CV_32F);
  cv::Mat spec;
  cv::dft(f, spec, cv::DFT_ROWS | cv::DFT_COMPLEX_OUTPUT);
  const int w = f.cols;
  for (int r = 0; r < spec.rows; ++r) {
    auto* p = spec.ptr<cv::Vec2f>(r);
    for (int k = 0; k < w; ++k) {
      const int freq = k <= w / 2 ? k : k - w;
      const double a = -2.0 * std::numbers::pi * freq * shift / w;
      const std::complex<double> z(p[k][0], p[k][1]);
      const auto y = z * std::complex<double>(std::cos(a), std::sin(a));
      p[k] = cv::Vec2f(static_cast<float>(y.real()), static_cast<float>(y.imag()));
    }
  }
  cv::Mat back;
  cv::dft(spec, back, cv::DFT_ROWS | cv::DFT_INVERSE | cv::DFT_SCALE | cv::DFT_REAL_OUTPUT);
  cv::Mat out;
  back.convertTo(out, CV_8U);
  return out;
}

cv::Mat addSensorNoise(const cv::Mat& grey8, std::mt19937& rng, double sigma) {
  cv::Mat noise(grey8.size(), CV_32F);
  cv::randn(noise, 0.0, sigma);
  (void)rng;
  cv::Mat f;
  grey8.convertTo(f, CV_32F);
  f += noise;
  cv::Mat out;
  f.convertTo(out, CV_8U);
  return out;
}

// Best refined peak of `live` against the matcher's reference.
IccPeak bestPeak(vigil::dsp::PanoramaMatcher& m, const cv::Mat& live) {
  std::array<IccPeak, 8> peaks{};
  const auto n = m.match(live, peaks, -1.0f);
  EXPECT_GT(n, 0u);
  return peaks[0];
}

TEST(Icc, RollByKGivesShiftK) {
  cv::Mat img(64, 360, CV_8UC1);
  cv::randu(img, 0, 256);
  cv::GaussianBlur(img, img, cv::Size(5, 5), 1.2);
  vigil::dsp::PanoramaMatcher m(360, 64, {360.0, 0.0});
  m.setReference(img);
  for (int k : {0, 1, 5, 37, 90, 179, 180, 181, 300, 359}) {
    const IccPeak p = bestPeak(m, roll(img, k));
    EXPECT_NEAR(p.shift_columns, vigil::dsp::wrapShift(k, 360), 0.01) << "k=" << k;
    EXPECT_GT(p.score, 0.97) << "identical content must correlate ~1";
  }
}

// Even widths take the batched row FFT, odd ones the row-by-row path: both
// must give the same contract.
TEST(Icc, OddAndEvenWidthsAgree) {
  for (int w : {359, 360, 361, 98, 7 * 11 * 2}) {
    cv::Mat img(24, w, CV_8UC1);
    cv::randu(img, 0, 256);
    cv::GaussianBlur(img, img, cv::Size(5, 5), 1.2);
    vigil::dsp::PanoramaMatcher m(w, 24, {360.0, 0.0});
    m.setReference(img);
    for (int k : {0, 1, 13, -w / 3}) {
      const IccPeak p = bestPeak(m, roll(img, k));
      EXPECT_NEAR(p.shift_columns, vigil::dsp::wrapShift(k, w), 0.01) << "w=" << w << " k=" << k;
      EXPECT_GT(p.score, 0.9) << "w=" << w;
    }
  }
}

TEST(Icc, FrontalMaskStillRecoversShiftAndScoresOne) {
  cv::Mat img(64, 360, CV_8UC1);
  cv::randu(img, 0, 256);
  cv::GaussianBlur(img, img, cv::Size(5, 5), 1.2);
  vigil::dsp::PanoramaMatcher m(360, 64, IccMasks{});  // frontal 180 deg, operator strip 40 deg
  m.setReference(img);
  EXPECT_EQ(m.correlator().keptColumns(), 181);
  for (int k : {-30, -5, 0, 3, 20, 45}) {
    const IccPeak p = bestPeak(m, roll(img, k));
    EXPECT_NEAR(p.shift_columns, k, 0.01) << "k=" << k;
    EXPECT_GT(p.score, 0.95);
  }
}

TEST(Icc, UnrelatedImagesScoreLow) {
  cv::Mat a(64, 360, CV_8UC1);
  cv::Mat b(64, 360, CV_8UC1);
  cv::randu(a, 0, 256);
  cv::randu(b, 0, 256);
  vigil::dsp::PanoramaMatcher m(360, 64, {360.0, 0.0});
  m.setReference(a);
  EXPECT_LT(bestPeak(m, b).score, 0.1);
}

TEST(FindPeaks, CircularMaximaSortedAndRefined) {
  std::vector<float> lambda(100, 0.0f);
  // A parabola centred at 10.3 and a lower one at 99.8 that wraps around.
  auto put = [&](double centre, double height) {
    for (int d = -2; d <= 2; ++d) {
      const int s = static_cast<int>(std::lround(centre)) + d;
      const double x = s - centre;
      lambda[static_cast<std::size_t>((s + 100) % 100)] = static_cast<float>(height - 0.1 * x * x);
    }
  };
  put(10.3, 0.9);
  put(99.8, 0.5);
  std::array<IccPeak, 4> peaks{};
  const auto n = vigil::dsp::findPeaks(lambda, 0.05f, peaks);
  ASSERT_EQ(n, 2u);
  EXPECT_NEAR(peaks[0].shift_columns, 10.3, 1e-4);
  EXPECT_NEAR(peaks[0].score, 0.9, 1e-4);
  EXPECT_NEAR(peaks[1].shift_columns, -0.2, 1e-4);  // wrapped into (-W/2, W/2]
  // Capacity 1 keeps only the best.
  std::array<IccPeak, 1> one{};
  EXPECT_EQ(vigil::dsp::findPeaks(lambda, 0.05f, one), 1u);
  EXPECT_NEAR(one[0].shift_columns, 10.3, 1e-4);
  // A floor above both peaks finds nothing.
  EXPECT_EQ(vigil::dsp::findPeaks(lambda, 0.95f, peaks), 0u);
}

// The real 360-degree photographs (CC0) in shared/data: every circular shift,
// with sensor-like noise, recovered within 0.05 column (median) and 0.2 (max);
// fractional (resampled) shifts within 0.1 column.
class RealPanoramas : public ::testing::TestWithParam<const char*> {};

TEST_P(RealPanoramas, EveryCircularShiftWithNoise) {
  VIGIL_REQUIRE_SHARED_DATA(dir, "equirect-hdri-blender");
  cv::Mat colour = cv::imread((dir / GetParam()).string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(colour.empty());
  // The elevation band a robot's camera sees (about +-45 deg), at a width the
  // test can sweep through completely in a sanitizer build.
  cv::Mat grey;
  cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
  cv::Mat band = grey.rowRange(grey.rows / 4, grey.rows * 3 / 4);
  cv::Mat pano;
  cv::resize(band, pano, cv::Size(512, 96), 0, 0, cv::INTER_AREA);

  std::mt19937 rng(7);
  vigil::dsp::PanoramaMatcher m(pano.cols, pano.rows, {360.0, 0.0});
  m.setReference(addSensorNoise(pano, rng, 2.0));
  std::vector<double> errors;
  for (int k = 0; k < pano.cols; ++k) {
    const IccPeak p = bestPeak(m, addSensorNoise(roll(pano, k), rng, 2.0));
    errors.push_back(std::abs(vigil::dsp::wrapShift(p.shift_columns - k, pano.cols)));
  }
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2];
  const double max = errors.back();
  RecordProperty("median_error_columns", std::to_string(median));
  RecordProperty("max_error_columns", std::to_string(max));
  EXPECT_LE(median, 0.05);
  EXPECT_LE(max, 0.2);

  std::vector<double> frac_errors;
  for (double s : {0.1, 0.25, 0.5, 0.75, 3.3, 17.5, 100.9, 255.25, -40.6}) {
    const IccPeak p = bestPeak(m, addSensorNoise(fractionalRoll(pano, s), rng, 2.0));
    const double e = std::abs(vigil::dsp::wrapShift(p.shift_columns - s, pano.cols));
    frac_errors.push_back(e);
    EXPECT_LE(e, 0.1) << "fractional shift " << s;
  }
  std::cout << GetParam() << ": integer shifts median " << median << " max " << max
            << " column; fractional max " << *std::max_element(frac_errors.begin(), frac_errors.end())
            << " column\n";
}

INSTANTIATE_TEST_SUITE_P(Shared, RealPanoramas, ::testing::Values("interior_srgb8.png", "studio_srgb8.png"));

}  // namespace

namespace {

constexpr double kDegree = std::numbers::pi / 180.0;

// theta = -shift (1 deg per column here).
TEST(PeakAgreeingWith, StrongestWithinToleranceElseNearest) {
  // The closed-loop case: estimate +2.5 deg, the true peak at theta -2.5 deg
  // (0.72), a clutter maximum nearer, at +3 deg (0.06).
  const std::array<IccPeak, 3> turn{IccPeak{2.5, 0.72}, IccPeak{-3.0, 0.06}, IccPeak{-60.0, 0.3}};
  const IccPeak* p = vigil::dsp::peakAgreeingWith(turn, 2.5 * kDegree, 1.0, 15.0 * kDegree, 1e9);
  ASSERT_NE(p, nullptr);
  EXPECT_DOUBLE_EQ(p->score, 0.72);
  // A strong peak outside the tolerance does not beat a weak one inside it
  // (the corridor's along-route mismatch near 180 deg, paper §3.5).
  const std::array<IccPeak, 2> corridor{IccPeak{-3.0, 0.15}, IccPeak{178.0, 0.9}};
  p = vigil::dsp::peakAgreeingWith(corridor, 2.0 * kDegree, 1.0, 15.0 * kDegree, 1e9);
  ASSERT_NE(p, nullptr);
  EXPECT_DOUBLE_EQ(p->score, 0.15);
  // None within the tolerance: the nearest, if within the search limit.
  const std::array<IccPeak, 2> far{IccPeak{-40.0, 0.2}, IccPeak{100.0, 0.8}};
  p = vigil::dsp::peakAgreeingWith(far, 0.0, 1.0, 15.0 * kDegree, 1e9);
  ASSERT_NE(p, nullptr);
  EXPECT_DOUBLE_EQ(p->score, 0.2);
  EXPECT_EQ(vigil::dsp::peakAgreeingWith(far, 0.0, 1.0, 15.0 * kDegree, 30.0 * kDegree), nullptr);
  EXPECT_EQ(vigil::dsp::peakAgreeingWith(std::span<const IccPeak>(), 0.0, 1.0, 15.0 * kDegree, 1e9), nullptr);
  // Azimuth wraps: +179 and -179 deg are 2 deg apart.
  const std::array<IccPeak, 2> wrap{IccPeak{179.0, 0.4}, IccPeak{90.0, 0.5}};
  p = vigil::dsp::peakAgreeingWith(wrap, 179.0 * kDegree, 1.0, 15.0 * kDegree, 1e9);
  ASSERT_NE(p, nullptr);
  EXPECT_DOUBLE_EQ(p->score, 0.4);
}

}  // namespace
