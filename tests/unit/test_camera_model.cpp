// Camera models (docs/algorithms.md §1.2).
#include <gtest/gtest.h>

#include <cmath>

#include "vigil/dsp/camera_model.hpp"

namespace {

using vigil::dsp::CatadioptricModel;
using vigil::dsp::EquirectModel;
using vigil::dsp::projectToImage;
using vigil::dsp::radiusAtElevation;
using vigil::dsp::validate;

CatadioptricModel mirror() {
  return {.cx_px = 400.0,
          .cy_px = 300.0,
          .r_inner_px = 40.0,
          .r_outer_px = 240.0,
          .elevation_inner_deg = -60.0,
          .elevation_outer_deg = 40.0,
          .radius_poly = {},
          .forward_angle_deg = 90.0,
          .flip = false};
}

TEST(CameraModel, LinearRadiusLawPinnedAtTheRingEdges) {
  const auto m = mirror();
  EXPECT_DOUBLE_EQ(radiusAtElevation(m, -60.0), 40.0);
  EXPECT_DOUBLE_EQ(radiusAtElevation(m, 40.0), 240.0);
  EXPECT_DOUBLE_EQ(radiusAtElevation(m, -10.0), 140.0);
}

TEST(CameraModel, PolynomialOverridesTheLinearLaw) {
  auto m = mirror();
  m.radius_poly = {150.0, 2.0, 0.01};  // r = 150 + 2e + 0.01e^2
  EXPECT_DOUBLE_EQ(radiusAtElevation(m, 10.0), 150.0 + 20.0 + 1.0);
  EXPECT_DOUBLE_EQ(radiusAtElevation(m, -20.0), 150.0 - 40.0 + 4.0);
  EXPECT_TRUE(validate(m));
  m.radius_poly = {150.0, 0.0, 0.05};  // turns around at 0 deg: not one-to-one
  const auto bad = validate(m);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("radius_poly"), std::string::npos);
}

TEST(CameraModel, CatadioptricAzimuthConvention) {
  auto m = mirror();
  const double r = radiusAtElevation(m, 0.0);
  // Ahead is up in the displayed image (forward_angle_deg 90).
  auto p = projectToImage(m, 0.0, 0.0);
  EXPECT_NEAR(p.x, 400.0, 1e-9);
  EXPECT_NEAR(p.y, 300.0 - r, 1e-9);
  // Unflipped: the robot's left is counter-clockwise on screen, i.e. image left.
  p = projectToImage(m, 90.0, 0.0);
  EXPECT_NEAR(p.x, 400.0 - r, 1e-9);
  EXPECT_NEAR(p.y, 300.0, 1e-9);
  // Flipped (mirror seen from below): the robot's left is image right.
  m.flip = true;
  p = projectToImage(m, 90.0, 0.0);
  EXPECT_NEAR(p.x, 400.0 + r, 1e-9);
  EXPECT_NEAR(p.y, 300.0, 1e-9);
  // Forward to the image right (0 deg), flipped: left is then image down.
  m.forward_angle_deg = 0.0;
  p = projectToImage(m, 90.0, 0.0);
  EXPECT_NEAR(p.x, 400.0, 1e-9);
  EXPECT_NEAR(p.y, 300.0 + r, 1e-9);
}

TEST(CameraModel, EquirectConvention) {
  EquirectModel e;  // ordinary equirect: centre column ahead, left-to-right turns right
  const cv::Size size(1024, 512);
  auto p = projectToImage(e, size, 0.0, 0.0);
  EXPECT_NEAR(p.x, 511.5, 1e-9);  // the seam between columns 511 and 512
  EXPECT_NEAR(p.y, 255.5, 1e-9);
  p = projectToImage(e, size, 90.0, 45.0);  // left and up
  EXPECT_NEAR(p.x, 511.5 - 256.0, 1e-9);
  EXPECT_NEAR(p.y, 127.5, 1e-9);
  e.azimuth_increases_right = false;
  e.forward_column_frac = 0.0;
  p = projectToImage(e, size, 90.0, -90.0);
  EXPECT_NEAR(p.x, 255.5, 1e-9);
  EXPECT_NEAR(p.y, 511.5, 1e-9);
}

TEST(CameraModel, ValidationNamesTheProblem) {
  auto m = mirror();
  EXPECT_TRUE(validate(m));
  m.r_outer_px = 30.0;
  auto r = validate(m);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("r_outer"), std::string::npos) << r.error().message;
  m = mirror();
  m.elevation_outer_deg = m.elevation_inner_deg;
  EXPECT_FALSE(validate(m));
  m = mirror();
  m.cx_px = std::nan("");
  EXPECT_FALSE(validate(m));
  m = mirror();
  r = validate(vigil::dsp::CameraModel{m}, cv::Size(300, 200));  // centre (400, 300) outside
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("centre"), std::string::npos) << r.error().message;
  EXPECT_TRUE(validate(vigil::dsp::CameraModel{m}, cv::Size(800, 600)));

  EquirectModel e;
  EXPECT_TRUE(validate(e));
  e.forward_column_frac = -0.1;
  r = validate(e);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("forward_column_frac"), std::string::npos);
  e = EquirectModel{};
  e.elevation_top_deg = -90.0;
  EXPECT_FALSE(validate(e));
}

}  // namespace
