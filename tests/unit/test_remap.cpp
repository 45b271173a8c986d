#include <gtest/gtest.h>

#include <algorithm>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "vigil/dsp/remap.hpp"

using vigil::dsp::BilinearRemap;

namespace {

void randomMaps(cv::Size out, cv::Size src, cv::Mat& mx, cv::Mat& my) {
  mx.create(out, CV_32FC1);
  my.create(out, CV_32FC1);
  cv::RNG rng(11);
  rng.fill(mx, cv::RNG::UNIFORM, -3.0, src.width + 2.0);
  rng.fill(my, cv::RNG::UNIFORM, -3.0, src.height + 2.0);
}

// Exact bilinear interpolation in double precision: the known answer.
double exactBilinear(const cv::Mat& src, double x, double y, int k) {
  const int x0 = std::min(static_cast<int>(x), src.cols - 2);
  const int y0 = std::min(static_cast<int>(y), src.rows - 2);
  const double fx = x - x0;
  const double fy = y - y0;
  auto at = [&](int yy, int xx) { return static_cast<double>(src.at<cv::Vec3b>(yy, xx)[k]); };
  return (1 - fx) * (1 - fy) * at(y0, x0) + fx * (1 - fy) * at(y0, x0 + 1) + (1 - fx) * fy * at(y0 + 1, x0) +
         fx * fy * at(y0 + 1, x0 + 1);
}

TEST(BilinearRemap, MatchesExactBilinearInsideTheImage) {
  cv::Mat src(120, 160, CV_8UC3);
  cv::randu(src, cv::Scalar::all(0), cv::Scalar::all(256));
  cv::Mat mx;
  cv::Mat my;
  randomMaps({90, 40}, src.size(), mx, my);
  BilinearRemap table(mx, my, src.size(), 3);
  cv::Mat ours;
  table.apply(src, ours);
  // Weights quantised to 1/128 pixel: at most 255/128 grey levels of weight
  // error plus rounding. Outside the image: 0.
  int compared = 0;
  for (int r = 0; r < ours.rows; ++r)
    for (int c = 0; c < ours.cols; ++c) {
      const double x = mx.at<float>(r, c);
      const double y = my.at<float>(r, c);
      const cv::Vec3b a = ours.at<cv::Vec3b>(r, c);
      if (x < 0 || y < 0 || x > src.cols - 1 || y > src.rows - 1) {
        EXPECT_EQ(a, cv::Vec3b(0, 0, 0));
        continue;
      }
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(a[k], exactBilinear(src, x, y, k), 2.5) << r << "," << c;
      ++compared;
    }
  EXPECT_GT(compared, 1500);
}

TEST(BilinearRemap, LumaEqualsGreyOfRemap) {
  cv::Mat src(100, 100, CV_8UC3);
  cv::randu(src, cv::Scalar::all(0), cv::Scalar::all(256));
  cv::GaussianBlur(src, src, cv::Size(3, 3), 1.0);
  cv::Mat mx;
  cv::Mat my;
  randomMaps({64, 32}, src.size(), mx, my);
  BilinearRemap table(mx, my, src.size(), 3);
  cv::Mat colour;
  cv::Mat grey_of_colour;
  cv::Mat luma;
  table.apply(src, colour);
  cv::cvtColor(colour, grey_of_colour, cv::COLOR_BGR2GRAY);
  table.applyLuma(src, luma);
  ASSERT_EQ(luma.type(), CV_8UC1);
  cv::Mat diff;
  cv::absdiff(luma, grey_of_colour, diff);
  double max_diff = 0;
  cv::minMaxLoc(diff, nullptr, &max_diff);
  EXPECT_LE(max_diff, 1.0);
}

TEST(BilinearRemap, ExactAtIntegerCoordinatesAndEdges) {
  cv::Mat src(10, 12, CV_8UC1);
  cv::randu(src, 0, 256);
  cv::Mat mx(10, 12, CV_32FC1);
  cv::Mat my(10, 12, CV_32FC1);
  for (int r = 0; r < 10; ++r)
    for (int c = 0; c < 12; ++c) {
      mx.at<float>(r, c) = static_cast<float>(c);
      my.at<float>(r, c) = static_cast<float>(r);
    }
  BilinearRemap table(mx, my, src.size(), 1);
  cv::Mat out;
  table.apply(src, out);
  EXPECT_EQ(cv::norm(out, src, cv::NORM_INF), 0.0);  // identity, last row/column included
}

TEST(BilinearRemap, RejectsWrongFrames) {
  cv::Mat mx(4, 4, CV_32FC1, cv::Scalar(1.0));
  cv::Mat my(4, 4, CV_32FC1, cv::Scalar(1.0));
  BilinearRemap table(mx, my, {8, 8}, 3);
  cv::Mat out;
  EXPECT_THROW(table.apply(cv::Mat(8, 8, CV_8UC1), out), cv::Exception);
  EXPECT_THROW(table.apply(cv::Mat(9, 8, CV_8UC3), out), cv::Exception);
  EXPECT_THROW(BilinearRemap(mx, my, {8, 8}, 2), std::invalid_argument);
}

}  // namespace
