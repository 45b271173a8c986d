#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <opencv2/core.hpp>

#include "vigil/dsp/patch_normalise.hpp"

using vigil::dsp::PatchNormaliseParams;
using vigil::dsp::PatchNormaliser;

namespace {

// Reference implementation: straight from eq. 1, double precision, explicit
// circular columns and clipped rows.
float referenceValue(const cv::Mat& img, int r, int c, int window, float sigma_floor) {
  const int half = window / 2;
  double s = 0.0;
  double q = 0.0;
  int n = 0;
  for (int dr = -half; dr <= half; ++dr) {
    const int rr = r + dr;
    if (rr < 0 || rr >= img.rows) continue;
    for (int dc = -half; dc <= half; ++dc) {
      const int cc = ((c + dc) % img.cols + img.cols) % img.cols;
      const double v = img.at<std::uint8_t>(rr, cc);
      s += v;
      q += v * v;
      ++n;
    }
  }
  const double mean = s / n;
  const double var = std::max(q / n - mean * mean, static_cast<double>(sigma_floor) * sigma_floor);
  return static_cast<float>((img.at<std::uint8_t>(r, c) - mean) / std::sqrt(var));
}

TEST(PatchNormaliser, MatchesEquationOneWithCircularAzimuth) {
  cv::Mat img(32, 90, CV_8UC1);
  cv::randu(img, 0, 256);
  PatchNormaliser norm(img.cols, img.rows, {17, 2.0f});
  cv::Mat out;
  norm.apply(img, out);
  ASSERT_EQ(out.type(), CV_32FC1);
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c)
      ASSERT_NEAR(out.at<float>(r, c), referenceValue(img, r, c, 17, 2.0f), 2e-4f) << r << "," << c;
}

TEST(PatchNormaliser, CircularShiftCommutes) {
  // Azimuth wraps: normalising a rolled panorama equals rolling the result.
  cv::Mat img(20, 64, CV_8UC1);
  cv::randu(img, 0, 256);
  cv::Mat rolled;
  cv::hconcat(img.colRange(64 - 5, 64), img.colRange(0, 64 - 5), rolled);
  PatchNormaliser norm(64, 20);
  cv::Mat a;
  cv::Mat b;
  norm.apply(img, a);
  norm.apply(rolled, b);
  cv::Mat a_rolled;
  cv::hconcat(a.colRange(64 - 5, 64), a.colRange(0, 64 - 5), a_rolled);
  EXPECT_LT(cv::norm(a_rolled, b, cv::NORM_INF), 1e-5);
}

TEST(PatchNormaliser, RemovesGainAndOffset) {
  cv::Mat img(24, 72, CV_8UC1);
  cv::randu(img, 40, 120);
  cv::Mat brighter;
  img.convertTo(brighter, CV_8UC1, 1.8, 20.0);  // stays below 255: no clipping
  PatchNormaliser norm(72, 24);
  cv::Mat a;
  cv::Mat b;
  norm.apply(img, a);
  norm.apply(brighter, b);
  EXPECT_LT(cv::norm(a, b, cv::NORM_INF), 0.05);
}

TEST(PatchNormaliser, FlatRegionStaysBoundedBySigmaFloor) {
  cv::Mat img(20, 40, CV_8UC1, cv::Scalar(100));
  img.at<std::uint8_t>(10, 20) = 101;  // one grey level of noise on a flat wall
  PatchNormaliser norm(40, 20, {17, 2.0f});
  cv::Mat out;
  norm.apply(img, out);
  double max_abs = 0.0;
  cv::minMaxLoc(cv::abs(out), nullptr, &max_abs);
  EXPECT_LT(max_abs, 0.51);  // 1 grey level / 2.0 floor
}

TEST(PatchNormaliser, RejectsBadParameters) {
  EXPECT_THROW(PatchNormaliser(64, 20, {16, 2.0f}), std::invalid_argument);
  EXPECT_THROW(PatchNormaliser(10, 20, {17, 2.0f}), std::invalid_argument);
  EXPECT_THROW(PatchNormaliser(64, 20, {17, 0.0f}), std::invalid_argument);
}

}  // namespace
