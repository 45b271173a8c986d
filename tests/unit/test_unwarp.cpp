// Unwarp geometry (docs/algorithms.md "Coordinates and conventions", §1.2).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test_data.hpp"
#include "vigil/dsp/mirror_calibration.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace {

using vigil::dsp::CatadioptricModel;
using vigil::dsp::EquirectModel;
using vigil::dsp::PanoramaSpec;
using vigil::dsp::Unwarper;

constexpr double kPi = 3.14159265358979323846;

CatadioptricModel testMirror(bool flip) {
  return {.cx_px = 320.5,
          .cy_px = 240.25,
          .r_inner_px = 30.0,
          .r_outer_px = 220.0,
          .elevation_inner_deg = -50.0,
          .elevation_outer_deg = 40.0,
          .radius_poly = {},
          .forward_angle_deg = 90.0,
          .flip = flip};
}

// One row per degree from +40 (row 0) to -50 (row 90).
PanoramaSpec degreeSpec() {
  return PanoramaSpec{360, 91, 40.0, -50.0};
}

Unwarper make(const vigil::dsp::CameraModel& model, cv::Size size, const PanoramaSpec& spec) {
  auto u = Unwarper::create(model, size, spec);
  EXPECT_TRUE(u) << (u ? "" : u.error().message);
  return u ? std::move(u).value() : Unwarper();
}

// A marker drawn where the conventions put a direction must land in the
// panorama pixel of that direction. Expected image points are worked out by
// hand here (not with projectToImage): forward is up in the image; without
// flip the robot's left is counter-clockwise on screen (to the image left),
// with flip it is clockwise (to the image right).
TEST(Unwarp, MarkerLandsAtItsAzimuthAndElevation) {
  struct Case {
    bool flip;
    double az_deg;
    double el_deg;
    double dir_x, dir_y;  // unit direction from the centre in the image (y down)
  };
  const double s45 = std::sqrt(0.5);
  const Case cases[] = {
      {false, 0.0, 10.0, 0.0, -1.0},    // ahead: up
      {false, 90.0, 10.0, -1.0, 0.0},   // left: image left
      {false, 270.0, -20.0, 1.0, 0.0},  // right: image right
      {false, 45.0, 0.0, -s45, -s45},   // ahead-left: up-left
      {true, 0.0, 10.0, 0.0, -1.0},     // ahead: up
      {true, 90.0, 10.0, 1.0, 0.0},     // left: image right (mirror)
      {true, 180.0, 30.0, 0.0, 1.0},    // behind: down
      {true, 45.0, -30.0, s45, -s45},   // ahead-left: up-right
  };
  for (const auto& c : cases) {
    const CatadioptricModel m = testMirror(c.flip);
    const double r = 30.0 + (c.el_deg + 50.0) / 90.0 * 190.0;  // linear law
    cv::Mat raw(480, 640, CV_8UC1, cv::Scalar(0));
    cv::circle(raw,
               cv::Point(static_cast<int>(std::lround((m.cx_px + r * c.dir_x) * 16)),
                         static_cast<int>(std::lround((m.cy_px + r * c.dir_y) * 16))),
               3 * 16, cv::Scalar(255), cv::FILLED, cv::LINE_AA, 4);
    const Unwarper u = make(m, raw.size(), degreeSpec());
    cv::Mat pano;
    u.unwarp(raw, pano);
    cv::Point max_loc;
    cv::minMaxLoc(pano, nullptr, nullptr, nullptr, &max_loc);
    const int want_col = static_cast<int>(std::lround(c.az_deg)) % 360;
    const int want_row = static_cast<int>(std::lround(40.0 - c.el_deg));
    EXPECT_NEAR(max_loc.x, want_col, 1) << "flip " << c.flip << " az " << c.az_deg;
    EXPECT_NEAR(max_loc.y, want_row, 1) << "flip " << c.flip << " el " << c.el_deg;
    // The float map itself, to a small fraction of a pixel.
    EXPECT_NEAR(u.mapX().at<float>(want_row, want_col), m.cx_px + r * c.dir_x, 1e-3);
    EXPECT_NEAR(u.mapY().at<float>(want_row, want_col), m.cy_px + r * c.dir_y, 1e-3);
  }
}

TEST(Unwarp, OutsideTheRingIsBlackInsideIsImage) {
  const cv::Mat white(480, 640, CV_8UC3, cv::Scalar(255, 255, 255));
  // Elevations from +60 to -70: rows above +40 (outside the rim) and below -50
  // (inside the camera's reflection) have no mirror image.
  const PanoramaSpec spec{360, 131, 60.0, -70.0};
  const Unwarper u = make(testMirror(true), white.size(), spec);
  cv::Mat pano;
  u.unwarp(white, pano);
  ASSERT_EQ(pano.type(), CV_8UC3);
  ASSERT_EQ(pano.size(), cv::Size(360, 131));
  for (int row = 0; row < pano.rows; ++row) {
    const double el = spec.elevationDeg(row);
    const double mean = cv::mean(pano.row(row))[0];
    if (el > 40.6 || el < -50.6) {
      EXPECT_EQ(mean, 0.0) << "row " << row;
    } else if (el < 39.4 && el > -49.4) {
      EXPECT_EQ(mean, 255.0) << "row " << row;
    }
  }
}

TEST(Unwarp, KeepsChannelsAndDoesNotReallocate) {
  const Unwarper u = make(testMirror(false), cv::Size(640, 480), PanoramaSpec{});
  cv::Mat grey(480, 640, CV_8UC1, cv::Scalar(90));
  cv::Mat colour(480, 640, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::Mat pano;
  u.unwarp(grey, pano);
  EXPECT_EQ(pano.type(), CV_8UC1);
  const uchar* data = pano.data;
  u.unwarp(grey, pano);
  EXPECT_EQ(pano.data, data);  // the per-frame path reuses the buffer
  cv::Mat pano3;
  u.unwarp(colour, pano3);
  EXPECT_EQ(pano3.channels(), 3);
  EXPECT_EQ(pano3.at<cv::Vec3b>(32, 0), cv::Vec3b(10, 20, 30));
  EXPECT_THROW(u.unwarp(cv::Mat(100, 100, CV_8UC1), pano), cv::Exception);
}

TEST(Unwarp, CreateRejectsBadInput) {
  EXPECT_FALSE(Unwarper::create(testMirror(false), cv::Size(640, 480), PanoramaSpec{4, 64, 30.0, -30.0}));
  EXPECT_FALSE(Unwarper::create(testMirror(false), cv::Size(640, 480), PanoramaSpec{360, 64, -30.0, 30.0}));
  CatadioptricModel bad = testMirror(false);
  bad.r_outer_px = 10.0;
  EXPECT_FALSE(Unwarper::create(bad, cv::Size(640, 480), PanoramaSpec{}));
  EXPECT_FALSE(Unwarper::create(testMirror(false), cv::Size(200, 100), PanoramaSpec{}));  // centre outside
  EquirectModel eq;
  eq.forward_column_frac = 1.5;
  EXPECT_FALSE(Unwarper::create(eq, cv::Size(1024, 512), PanoramaSpec{}));
}

cv::Mat randomImage(cv::Size size, int type, unsigned seed) {
  cv::Mat m(size, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

// Full-size equirect with matched rows: column u of the panorama (azimuth
// 360u/W to the LEFT) must be input column 512 - u: ordinary equirect images
// turn right from left to right, and the azimuth wraps around the seam.
TEST(Unwarp, EquirectAzimuthRunsLeftAndWraps) {
  const cv::Mat in = randomImage(cv::Size(1024, 512), CV_8UC3, 3);
  EquirectModel eq;
  eq.forward_column_frac = 0.5 + 0.5 / 1024.0;  // pixel centre of column 512
  const double half_row = 180.0 / 512.0 / 2.0;
  const PanoramaSpec spec{1024, 512, 90.0 - half_row, -90.0 + half_row};
  const Unwarper u = make(eq, in.size(), spec);
  cv::Mat pano;
  u.unwarp(in, pano);
  cv::Mat expected(in.size(), in.type());
  for (int col = 0; col < 1024; ++col) in.col(((512 - col) % 1024 + 1024) % 1024).copyTo(expected.col(col));
  EXPECT_EQ(cv::norm(pano, expected, cv::NORM_INF), 0.0);

  // forward_column_frac 0.5: straight ahead is the seam between columns 511
  // and 512, so panorama column 512 samples between input columns 1023 and 0.
  eq.forward_column_frac = 0.5;
  const Unwarper u2 = make(eq, in.size(), spec);
  u2.unwarp(in, pano);
  for (int row = 0; row < 512; row += 37) {
    for (int ch = 0; ch < 3; ++ch) {
      const double want = 0.5 * (in.at<cv::Vec3b>(row, 1023)[ch] + in.at<cv::Vec3b>(row, 0)[ch]);
      EXPECT_NEAR(pano.at<cv::Vec3b>(row, 512)[ch], want, 1.0);
    }
  }
}

TEST(Unwarp, EquirectRowsBeyondTheInputAreBlack) {
  const cv::Mat in(256, 1024, CV_8UC1, cv::Scalar(200));
  EquirectModel eq;
  eq.elevation_top_deg = 45.0;
  eq.elevation_bottom_deg = -45.0;
  const PanoramaSpec spec{360, 121, 60.0, -60.0};  // one row per degree
  const Unwarper u = make(eq, in.size(), spec);
  cv::Mat pano;
  u.unwarp(in, pano);
  EXPECT_EQ(cv::mean(pano.row(0))[0], 0.0);
  EXPECT_EQ(cv::mean(pano.row(120))[0], 0.0);
  EXPECT_EQ(cv::mean(pano.row(60))[0], 200.0);
  EXPECT_EQ(cv::mean(pano.row(16))[0], 200.0);   // +44 deg
  EXPECT_EQ(u.mapX().at<float>(0, 0), -100.0F);  // "no image" in the float maps too
}

// The real panorama resampled to half size with matching conventions is
// exactly what a plain bilinear resize gives.
TEST(Unwarp, EquirectHalfSizeEqualsPlainResize) {
  VIGIL_REQUIRE_SHARED_DATA(path, "equirect-hdri-blender/studio_srgb8.png");
  const cv::Mat in = cv::imread(path.string(), cv::IMREAD_COLOR);
  ASSERT_EQ(in.size(), cv::Size(1024, 512));
  EquirectModel eq;
  eq.azimuth_increases_right = false;     // panorama columns run the same way as the input
  eq.forward_column_frac = 1.0 / 1024.0;  // column 0 samples x = 0.5, as resize does
  const double deg_per_row = 180.0 / 512.0;
  const PanoramaSpec spec{512, 256, 90.0 - deg_per_row, 90.0 - 511.0 * deg_per_row};
  const Unwarper u = make(eq, in.size(), spec);
  cv::Mat pano;
  u.unwarp(in, pano);
  cv::Mat resized;
  cv::resize(in, resized, cv::Size(512, 256), 0, 0, cv::INTER_LINEAR);
  EXPECT_LE(cv::norm(pano, resized, cv::NORM_INF), 1.0);  // fixed-point rounding only
}

// Normalised correlation of a and b circularly shifted by s columns, over the
// pixels where both have image.
double shiftedCorrelation(const cv::Mat& a, const cv::Mat& b, int s) {
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0, n = 0;
  for (int row = 0; row < a.rows; ++row) {
    for (int col = 0; col < a.cols; ++col) {
      const double va = a.at<uchar>(row, col);
      const double vb = b.at<uchar>(row, ((col - s) % b.cols + b.cols) % b.cols);
      if (va == 0 || vb == 0) continue;
      sa += va;
      sb += vb;
      saa += va * va;
      sbb += vb * vb;
      sab += va * vb;
      n += 1;
    }
  }
  const double cov = sab / n - (sa / n) * (sb / n);
  return cov / std::sqrt((saa / n - (sa / n) * (sa / n)) * (sbb / n - (sb / n) * (sb / n)));
}

// Rotating the raw image about the mirror centre by alpha (counter-clockwise
// as displayed) turns the world about the robot: the panorama shifts
// circularly by +alpha*W/360 columns without flip, -alpha*W/360 with flip.
TEST(Unwarp, RotatingTheRawImageShiftsThePanorama) {
  VIGIL_REQUIRE_SHARED_DATA(dir, "omnidir-catadioptric-indoor");
  cv::Mat raw = cv::imread((dir / "1.jpg").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(raw.empty());
  const auto cal = vigil::dsp::calibrateMirror(raw);
  ASSERT_TRUE(cal) << cal.error().message;
  const double alpha_deg = 25.0;
  cv::Mat rotated;
  cv::warpAffine(
      raw, rotated,
      cv::getRotationMatrix2D(cv::Point2f(static_cast<float>(cal->cx_px), static_cast<float>(cal->cy_px)),
                              alpha_deg, 1.0),
      raw.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  for (bool flip : {false, true}) {
    CatadioptricModel m;
    m.cx_px = cal->cx_px;
    m.cy_px = cal->cy_px;
    m.r_inner_px = cal->r_inner_px;
    m.r_outer_px = cal->r_outer_px;
    m.elevation_inner_deg = -73.7;
    m.elevation_outer_deg = 48.0;
    m.flip = flip;
    const PanoramaSpec spec{360, 64, 30.0, -30.0};
    const Unwarper u = make(m, raw.size(), spec);
    cv::Mat p0, p1;
    u.unwarp(raw, p0);
    u.unwarp(rotated, p1);
    const int k = static_cast<int>(std::lround((flip ? -alpha_deg : alpha_deg) * spec.width / 360.0));
    int best_s = 0;
    double best = -2.0;
    for (int s = 0; s < spec.width; ++s) {
      const double c = shiftedCorrelation(p1, p0, s);
      if (c > best) {
        best = c;
        best_s = s;
      }
    }
    const int want = ((k % spec.width) + spec.width) % spec.width;
    EXPECT_NEAR(best_s, want, 1) << "flip " << flip;
    EXPECT_GT(shiftedCorrelation(p1, p0, want), 0.9) << "flip " << flip;
    EXPECT_LT(shiftedCorrelation(p1, p0, (spec.width - want) % spec.width), 0.7)
        << "flip " << flip << ": wrong sign";
  }
}

}  // namespace
