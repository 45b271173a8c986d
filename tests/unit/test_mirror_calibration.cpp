// Mirror-ring calibration (docs/algorithms.md §1.2): synthetic rings with a
// known answer and the 15 real images of one camera.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "synthetic_mirror.hpp"
#include "test_data.hpp"
#include "vigil/dsp/mirror_calibration.hpp"

namespace {

using vigil::dsp::calibrateMirror;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST(MirrorCalibration, RecoversSyntheticRingWithinOnePixel) {
  // The rim runs past the top and bottom of the image, the ring holds strong
  // inner circles (one concentric) and a rod, and the wall is bright.
  for (unsigned seed = 1; seed <= 4; ++seed) {
    vigil::test::SyntheticRing ring;
    ring.cx_px += 2.7 * seed;
    ring.cy_px -= 1.9 * seed;
    ring.r_outer_px += 1.3 * seed;
    const cv::Mat image = vigil::test::renderSyntheticMirror(ring, seed);
    const auto cal = calibrateMirror(image);
    ASSERT_TRUE(cal) << cal.error().message;
    const double centre_err = std::hypot(cal->cx_px - ring.cx_px, cal->cy_px - ring.cy_px);
    std::cout << "seed " << seed << ": centre error " << centre_err << " px, r_outer error "
              << cal->r_outer_px - ring.r_outer_px << " px, r_inner error "
              << cal->r_inner_px - ring.r_inner_px << " px\n";
    EXPECT_LT(centre_err, 1.0);
    EXPECT_NEAR(cal->r_outer_px, ring.r_outer_px, 1.0);
    EXPECT_NEAR(cal->r_inner_px, ring.r_inner_px, 1.0);
    EXPECT_GT(cal->rim_support, 0.8);
  }
}

TEST(MirrorCalibration, GreyInputGivesTheSameAnswer) {
  const vigil::test::SyntheticRing ring;
  const cv::Mat bgr = vigil::test::renderSyntheticMirror(ring, 7);
  cv::Mat grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  const auto a = calibrateMirror(bgr);
  const auto b = calibrateMirror(grey);
  ASSERT_TRUE(a && b);
  EXPECT_NEAR(a->cx_px, b->cx_px, 1e-6);
  EXPECT_NEAR(a->r_outer_px, b->r_outer_px, 1e-6);
}

TEST(MirrorCalibration, RejectsImagesWithoutAMirror) {
  EXPECT_FALSE(calibrateMirror(cv::Mat()));
  EXPECT_FALSE(calibrateMirror(cv::Mat(32, 32, CV_8UC1, cv::Scalar(0))));
  EXPECT_FALSE(calibrateMirror(cv::Mat(100, 100, CV_32FC1, cv::Scalar(0))));
  const auto flat = calibrateMirror(cv::Mat(480, 640, CV_8UC3, cv::Scalar(128, 128, 128)));
  ASSERT_FALSE(flat);
  EXPECT_NE(flat.error().message.find("rim"), std::string::npos) << flat.error().message;
}

// The 15 images come from one camera and mirror: the ring centre must agree.
TEST(MirrorCalibration, RealImagesOfOneCameraAgree) {
  VIGIL_REQUIRE_SHARED_DATA(dir, "omnidir-catadioptric-indoor");
  std::vector<double> cx, cy, r_in, r_out;
  for (int i = 1; i <= 15; ++i) {
    const auto path = dir / (std::to_string(i) + ".jpg");
    const cv::Mat image = cv::imread(path.string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty()) << path;
    const auto cal = calibrateMirror(image);
    ASSERT_TRUE(cal) << path << ": " << cal.error().message;
    cx.push_back(cal->cx_px);
    cy.push_back(cal->cy_px);
    r_in.push_back(cal->r_inner_px);
    r_out.push_back(cal->r_outer_px);
    // The ring is a large part of the frame and the blob a small one.
    EXPECT_GT(cal->r_outer_px, 0.3 * image.cols) << path;
    EXPECT_LT(cal->r_inner_px, 0.3 * cal->r_outer_px) << path;
  }
  const double mcx = median(cx);
  const double mcy = median(cy);
  double max_dist = 0.0;
  double max_r_out_dev = 0.0;
  double max_r_in_dev = 0.0;
  for (std::size_t i = 0; i < cx.size(); ++i) {
    max_dist = std::max(max_dist, std::hypot(cx[i] - mcx, cy[i] - mcy));
    max_r_out_dev = std::max(max_r_out_dev, std::abs(r_out[i] - median(r_out)));
    max_r_in_dev = std::max(max_r_in_dev, std::abs(r_in[i] - median(r_in)));
  }
  std::cout << "median centre (" << mcx << ", " << mcy << ") px, r_inner " << median(r_in) << " px, r_outer "
            << median(r_out) << " px; max centre distance to the median " << max_dist
            << " px, max r_outer deviation " << max_r_out_dev << " px, max r_inner deviation " << max_r_in_dev
            << " px\n";
  EXPECT_LE(max_dist, 3.0);
  EXPECT_LE(max_r_out_dev, 3.0);
  EXPECT_LE(max_r_in_dev, 4.0);
}

}  // namespace
