// Per-scanline DP stereo (paper §4.2; S&S 2002): known answers on a shifted
// texture, and the Middlebury v2 bad-pixel figures against the published
// DP's (Tsukuba 4.12 %, Venus 10.1 %, non-occluded, |error| > 1).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "allocation_counter.hpp"
#include "test_data.hpp"
#include "vigil/dsp/dp_stereo.hpp"

namespace {

using vigil::dsp::DpStereo;
using vigil::dsp::DpStereoParams;

cv::Mat texture(int width, int height, int channels, unsigned seed) {
  cv::Mat noise(height, width, CV_8UC(channels));
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 1.0);
  cv::normalize(smooth, smooth, 0, 255, cv::NORM_MINMAX);
  return smooth;
}

// right(x) = left(x + d): left pixel x matches right pixel x - d.
cv::Mat shiftedRight(const cv::Mat& left, int d) {
  cv::Mat right(left.size(), left.type(), cv::Scalar::all(0));
  for (int x = 0; x < left.cols; ++x) {
    const int src = x + d;
    if (src >= 0 && src < left.cols) left.col(src).copyTo(right.col(x));
  }
  return right;
}

DpStereo make(int dmin, int dmax) {
  DpStereoParams p;
  p.min_disparity = dmin;
  p.max_disparity = dmax;
  auto s = DpStereo::create(p);
  EXPECT_TRUE(s.hasValue()) << (s ? "" : s.error().message);
  return std::move(s).value();
}

void expectExact(int d, int dmin, int dmax, int channels) {
  const cv::Mat left = texture(200, 40, channels, 11u + static_cast<unsigned>(d + 100));
  const cv::Mat right = shiftedRight(left, d);
  DpStereo stereo = make(dmin, dmax);
  cv::Mat disp;
  cv::Mat occ;
  stereo.compute(left, right, disp, occ);
  ASSERT_EQ(disp.type(), CV_16SC1);
  ASSERT_EQ(occ.type(), CV_8UC1);
  const int margin = std::abs(d) + 4;
  int wrong = 0;
  for (int y = 0; y < disp.rows; ++y)
    for (int x = margin; x < disp.cols - margin; ++x)
      if (disp.at<std::int16_t>(y, x) != d || occ.at<std::uint8_t>(y, x) != 0) ++wrong;
  EXPECT_EQ(wrong, 0) << "d = " << d << " in [" << dmin << ", " << dmax << "], " << channels << " channel(s)";
}

TEST(DpStereo, ShiftedTextureRecoversTheShiftExactly) {
  expectExact(5, 0, 16, 3);
  expectExact(0, 0, 16, 3);
  expectExact(16, 0, 16, 3);
  expectExact(-7, -16, 16, 3);
  expectExact(9, -16, 16, 3);
  expectExact(3, 0, 8, 1);
  expectExact(6, 2, 12, 3);  // min disparity above 0
}

TEST(DpStereo, MatchedPartnersLieInsideTheRightImage) {
  const cv::Mat left = texture(160, 16, 3, 5);
  const int d = 8;
  DpStereo stereo = make(0, 16);
  cv::Mat disp;
  cv::Mat occ;
  stereo.compute(left, shiftedRight(left, d), disp, occ);
  // The border cells of the grid are free starts/ends, never matches
  // against pixels outside the image.
  for (int y = 0; y < disp.rows; ++y)
    for (int x = 0; x < disp.cols; ++x)
      if (occ.at<std::uint8_t>(y, x) == 0) {
        const int xr = x - disp.at<std::int16_t>(y, x);
        EXPECT_GE(xr, 0);
        EXPECT_LT(xr, disp.cols);
      }
}

TEST(DpStereo, RejectsBadParameters) {
  DpStereoParams p;
  p.min_disparity = 5;
  p.max_disparity = 4;
  EXPECT_FALSE(DpStereo::create(p).hasValue());
  p = {};
  p.occlusion_cost = 0;
  EXPECT_FALSE(DpStereo::create(p).hasValue());
  p = {};
  p.max_disparity = 255;
  p.min_disparity = -255;
  EXPECT_FALSE(DpStereo::create(p).hasValue());
  p = {};
  p.presmooth_sigma = -1.0;
  EXPECT_FALSE(DpStereo::create(p).hasValue());
}

TEST(DpStereo, FillTakesTheBackgroundSide) {
  cv::Mat disp = (cv::Mat_<std::int16_t>(1, 8) << 3, 9, 0, 0, 9, 5, 0, 0);
  cv::Mat occ = (cv::Mat_<std::uint8_t>(1, 8) << 0, 0, 255, 255, 0, 0, 255, 255);
  vigil::dsp::fillOcclusionsFromBackground(disp, occ);
  const cv::Mat want = (cv::Mat_<std::int16_t>(1, 8) << 3, 9, 9, 9, 9, 5, 5, 5);
  EXPECT_EQ(cv::countNonZero(disp != want), 0);
  disp = (cv::Mat_<std::int16_t>(1, 6) << 0, 0, 4, 12, 0, 7);
  occ = (cv::Mat_<std::uint8_t>(1, 6) << 255, 255, 0, 0, 255, 0);
  vigil::dsp::fillOcclusionsFromBackground(disp, occ);
  const cv::Mat want2 = (cv::Mat_<std::int16_t>(1, 6) << 4, 4, 4, 12, 7, 7);
  EXPECT_EQ(cv::countNonZero(disp != want2), 0);
}

TEST(DpStereo, ReusesItsBuffersAtOneSize) {
  const cv::Mat left = texture(120, 20, 3, 9);
  const cv::Mat right = shiftedRight(left, 4);
  DpStereo stereo = make(-8, 8);
  cv::Mat disp;
  cv::Mat occ;
  stereo.compute(left, right, disp, occ);
  const cv::Mat first = disp.clone();
  const auto* data = disp.data;
  stereo.compute(left, right, disp, occ);
  EXPECT_EQ(disp.data, data);
  EXPECT_EQ(cv::countNonZero(disp != first), 0);
  std::uint64_t allocations = 0;
  {
    vigil::test::AllocationScope scope;
    stereo.compute(left, right, disp, occ);
    vigil::dsp::fillOcclusionsFromBackground(disp, occ);
    allocations = scope.count();
  }
  EXPECT_EQ(allocations, 0u);
}

// Bad pixels in percent: |d - gt| > 1 on the v2 non-occluded mask, after
// filling occlusions from the background as the evaluation expects.
double badPixels(const std::filesystem::path& dir, int dmax) {
  const cv::Mat left = cv::imread((dir / "imL.png").string(), cv::IMREAD_COLOR);
  const cv::Mat right = cv::imread((dir / "imR.png").string(), cv::IMREAD_COLOR);
  const cv::Mat gt = cv::imread((dir / "groundtruth.png").string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat mask = cv::imread((dir / "nonocc.png").string(), cv::IMREAD_GRAYSCALE);
  std::ifstream info(dir / "info.txt");
  double scale = 0.0;
  info >> scale;
  EXPECT_FALSE(left.empty() || right.empty() || gt.empty() || mask.empty() || scale <= 0.0) << dir;
  DpStereo stereo = make(0, dmax);
  cv::Mat disp;
  cv::Mat occ;
  stereo.compute(left, right, disp, occ);
  vigil::dsp::fillOcclusionsFromBackground(disp, occ);
  long n = 0;
  long bad = 0;
  for (int y = 0; y < disp.rows; ++y)
    for (int x = 0; x < disp.cols; ++x) {
      if (mask.at<std::uint8_t>(y, x) != 255) continue;
      ++n;
      if (std::abs(disp.at<std::int16_t>(y, x) - gt.at<std::uint8_t>(y, x) / scale) > 1.0) ++bad;
    }
  EXPECT_GT(n, 0);
  return n > 0 ? 100.0 * static_cast<double>(bad) / static_cast<double>(n) : 100.0;
}

TEST(DpStereo, MiddleburyTsukubaAtMostThePublishedDp) {
  VIGIL_REQUIRE_SHARED_DATA(data, "middlebury-v2");
  const double bad = badPixels(data / "tsukuba", 15);  // 16 levels (info.txt)
  std::printf("Tsukuba bad pixels (nonocc, >1): %.2f %% (published DP 4.12 %%)\n", bad);
  EXPECT_LE(bad, 4.12);
}

TEST(DpStereo, MiddleburyVenusAtMostThePublishedDp) {
  VIGIL_REQUIRE_SHARED_DATA(data, "middlebury-v2");
  const double bad = badPixels(data / "venus", 19);  // 20 levels (info.txt)
  std::printf("Venus bad pixels (nonocc, >1): %.2f %% (published DP 10.1 %%)\n", bad);
  EXPECT_LE(bad, 10.1);
}

}  // namespace
