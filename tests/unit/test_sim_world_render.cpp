// WorldRenderer: raw frames agree with direct panoramas through dsp::Unwarper,
// the truth mask is exactly where the inserted object is seen, lighting and
// time behave, and everything is deterministic for a seed.
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "test_data.hpp"
#include "vigil/drivers/sim/renderer.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace sim = vigil::drivers::sim;
namespace dsp = vigil::dsp;

namespace {

const sim::World& lab() {
  static const sim::World world = [] {
    auto w = sim::loadWorld(std::filesystem::path(VIGIL_SOURCE_DIR) / "config/worlds/lab.toml");
    if (!w) throw std::runtime_error(w.error().message);
    return *w;
  }();
  return world;
}

// The demo's camera: 640x480, ring 45..230 px, -50..+30 deg.
dsp::CatadioptricModel mirror() {
  dsp::CatadioptricModel m;
  m.cx_px = 320.0;
  m.cy_px = 240.0;
  m.r_inner_px = 45.0;
  m.r_outer_px = 230.0;
  m.elevation_inner_deg = -50.0;
  m.elevation_outer_deg = 30.0;
  return m;
}

dsp::PanoramaSpec spec() {
  dsp::PanoramaSpec s;
  s.width = 360;
  s.height = 64;
  s.elevation_top_deg = 25.0;
  s.elevation_bottom_deg = -45.0;
  return s;
}

sim::Scenario ideal() {
  sim::Scenario s;
  s.effects = sim::CameraEffects::none();
  return s;
}

const sim::Pose2D kPose{3.0, 1.2, 0.3};

cv::Mat grey(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  g.convertTo(g, CV_32F);
  return g;
}

double correlation(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Scalar ma, sa, mb, sb;
  cv::meanStdDev(a, ma, sa, mask);
  cv::meanStdDev(b, mb, sb, mask);
  cv::Mat prod = (a - ma[0]).mul(b - mb[0]);
  return cv::mean(prod, mask)[0] / (sa[0] * sb[0]);
}

TEST(SimRender, RawUnwarpedMatchesTheDirectPanorama) {
  sim::WorldRenderer r(lab(), mirror(), {640, 480}, ideal());
  auto unwarper = dsp::Unwarper::create(dsp::CameraModel(mirror()), {640, 480}, spec());
  ASSERT_TRUE(unwarper) << unwarper.error().message;
  for (const sim::Pose2D& pose : {kPose, sim::Pose2D{8.0, 5.0, 2.0}, sim::Pose2D{1.5, 6.0, -1.4}}) {
    cv::Mat raw, unwarped, direct;
    r.renderRaw(pose, 0.0, raw);
    unwarper->unwarp(raw, unwarped);
    r.renderPanorama(pose, 0.0, spec(), direct);
    // Compare slightly smoothed images: the two sample the textures at
    // different rates (raw ~0.4 deg per pixel, panorama ~1.1 deg).
    cv::Mat a = grey(unwarped), b = grey(direct);
    cv::GaussianBlur(a, a, {5, 5}, 1.0);
    cv::GaussianBlur(b, b, {5, 5}, 1.0);
    cv::Mat valid = grey(unwarped) > 0;
    const double corr = correlation(a, b, valid);
    cv::Mat diff;
    cv::absdiff(grey(unwarped), grey(direct), diff);
    const double mad = cv::mean(diff, valid)[0];
    std::printf(
        "[ figures  ] pose (%.1f, %.1f, %.1f): unwarped raw vs direct panorama: corr %.3f, mean |diff| %.1f "
        "grey levels\n",
        pose.x_m, pose.y_m, pose.heading_rad, corr, mad);
    EXPECT_GT(corr, 0.9);
    EXPECT_LT(mad, 14.0);
    // The same comparison a quarter turn off must fail: the test can fail.
    cv::Mat shifted;
    cv::Mat bs = b.clone();
    const int q = spec().width / 4;
    cv::hconcat(bs.colRange(q, bs.cols), bs.colRange(0, q), shifted);
    EXPECT_LT(correlation(a, shifted, valid), 0.6);
  }
}

TEST(SimRender, RawFrameHasTheRingAndItsBlindSpots) {
  sim::WorldRenderer r(lab(), mirror(), {640, 480}, ideal());
  cv::Mat raw;
  r.renderRaw(kPose, 0.0, raw);
  ASSERT_EQ(raw.type(), CV_8UC3);
  ASSERT_EQ(raw.size(), cv::Size(640, 480));
  const cv::Vec3b centre = raw.at<cv::Vec3b>(240, 320);
  const cv::Vec3b corner = raw.at<cv::Vec3b>(5, 5);
  EXPECT_LT(centre[1], 30);  // the camera's own reflection
  EXPECT_LT(corner[1], 60);  // outside the mirror
  cv::Mat ring = grey(raw)(cv::Rect(320 - 150, 240 - 150, 300, 300));
  cv::Scalar mean, sd;
  cv::meanStdDev(ring, mean, sd);
  EXPECT_GT(sd[0], 15.0);  // textured, not flat
}

// Counts pixels set in a but not in b.
int outside(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat x;
  cv::bitwise_and(a, ~b, x);
  return cv::countNonZero(x);
}

TEST(SimRender, TruthMaskIsExactlyWhereTheSuitcaseIsSeen) {
  sim::Scenario with = ideal();
  with.suitcase = true;
  sim::WorldRenderer plain(lab(), mirror(), {640, 480}, ideal());
  sim::WorldRenderer anomalous(lab(), mirror(), {640, 480}, with);
  dsp::PanoramaSpec big = spec();
  big.width = 720;
  big.height = 128;
  cv::Mat a, b, mask, empty_mask;
  plain.renderPanorama(kPose, 0.0, big, a, &empty_mask);
  anomalous.renderPanorama(kPose, 0.0, big, b, &mask);
  EXPECT_EQ(cv::countNonZero(empty_mask), 0);
  const int masked = cv::countNonZero(mask);
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  cv::Mat changed;
  cv::cvtColor(diff, changed, cv::COLOR_BGR2GRAY);
  changed = changed > 0;
  const int n_changed = cv::countNonZero(changed);
  std::printf("[ figures  ] suitcase: %d mask pixels, %d changed, %d changed outside the mask\n", masked,
              n_changed, outside(changed, mask));
  EXPECT_GT(masked, 100);
  EXPECT_EQ(outside(changed, mask), 0);                  // every change is masked
  EXPECT_GT(n_changed, static_cast<int>(0.9 * masked));  // and the masked pixels do change

  // Behind a floor-to-ceiling wall the suitcase is invisible: empty mask.
  sim::World walled = lab();
  sim::Shape wall;
  wall.name = "screen-wall";
  wall.kind = sim::ShapeKind::kPlane;
  wall.from = {6.0, 0.3};
  wall.to = {6.0, 3.2};
  wall.z_max_m = walled.ceiling_height_m;
  wall.texture = walled.floor_texture;
  walled.shapes.push_back(wall);
  sim::WorldRenderer hidden(walled, mirror(), {640, 480}, with);
  hidden.renderPanorama(kPose, 0.0, big, b, &mask);
  EXPECT_EQ(cv::countNonZero(mask), 0);
}

TEST(SimRender, PersonMovesWithTime) {
  sim::Scenario s = ideal();
  s.person = true;
  sim::WorldRenderer r(lab(), mirror(), {640, 480}, s);
  const sim::Pose2D pose{8.6, 3.0, 1.5708};  // on the route, looking along the person's path
  cv::Mat pano, m0, m2;
  r.renderPanorama(pose, 0.5, spec(), pano, &m0);
  r.renderPanorama(pose, 2.5, spec(), pano, &m2);
  const auto& person = lab().person;
  const sim::Point2 p0 = sim::personPosition(person, 0.5);
  const sim::Point2 p2 = sim::personPosition(person, 2.5);
  EXPECT_NEAR(std::hypot(p2.x_m - p0.x_m, p2.y_m - p0.y_m), 2.0 * person.speed_mps, 1e-6);
  ASSERT_GT(cv::countNonZero(m0), 20);
  ASSERT_GT(cv::countNonZero(m2), 20);
  // Nearer means larger in the panorama; and it moves in azimuth.
  const double d0 = std::hypot(p0.x_m - pose.x_m, p0.y_m - pose.y_m);
  const double d2 = std::hypot(p2.x_m - pose.x_m, p2.y_m - pose.y_m);
  EXPECT_EQ(d2<d0, cv::countNonZero(m2)> cv::countNonZero(m0));
  const cv::Moments a = cv::moments(m0, true), b = cv::moments(m2, true);
  const double col0 = a.m10 / a.m00, col2 = b.m10 / b.m00;
  std::printf("[ figures  ] person: mask %d -> %d px, centroid column %.1f -> %.1f\n", cv::countNonZero(m0),
              cv::countNonZero(m2), col0, col2);
  EXPECT_GT(std::abs(col2 - col0), 3.0);
}

TEST(SimRender, DeterministicForASeed) {
  sim::Scenario s;  // default effects: auto gain, vignetting, blur, noise
  s.effects.jpeg_quality = 85;
  s.person = true;
  sim::WorldRenderer a(lab(), mirror(), {640, 480}, s);
  sim::WorldRenderer b(lab(), mirror(), {640, 480}, s);
  s.seed = 2;
  sim::WorldRenderer c(lab(), mirror(), {640, 480}, s);
  cv::Mat fa, fb, fc;
  for (double t : {0.0, 1.0 / 15.0, 2.0 / 15.0}) {
    a.renderRaw(kPose, t, fa);
    b.renderRaw(kPose, t, fb);
    c.renderRaw(kPose, t, fc);
    EXPECT_EQ(cv::norm(fa, fb, cv::NORM_INF), 0.0) << "t = " << t;
    EXPECT_GT(cv::norm(fa, fc, cv::NORM_L1), 0.0) << "t = " << t;
  }
  // Noise differs frame to frame for one seed.
  cv::Mat f1;
  a.renderRaw(kPose, 1.0, f1);
  a.renderRaw(kPose, 1.5, fa);
  EXPECT_GT(cv::norm(fa, f1, cv::NORM_L1), 0.0);
}

TEST(SimRender, DimLightScalesBrightnessByTheGain) {
  sim::WorldRenderer r(lab(), mirror(), {640, 480}, ideal());
  cv::Mat normal, dim;
  r.renderPanorama(kPose, 0.0, spec(), normal);
  sim::Scenario s = ideal();
  s.light_gain = 0.6;
  r.setScenario(s);
  r.renderPanorama(kPose, 0.0, spec(), dim);
  const double ratio = cv::mean(grey(dim))[0] / cv::mean(grey(normal))[0];
  std::printf("[ figures  ] dim 0.6: brightness ratio %.3f\n", ratio);
  EXPECT_NEAR(ratio, 0.6, 0.02);

  // Lamp off: darker only where the lamp region is in view.
  s.light_gain = 1.0;
  s.lamp_off = true;
  r.setScenario(s);
  cv::Mat lamp_off;
  const sim::Pose2D in_region{8.6, 6.0, 0.0};
  r.renderPanorama(in_region, 0.0, spec(), lamp_off);
  r.setScenario(ideal());
  r.renderPanorama(in_region, 0.0, spec(), normal);
  EXPECT_LT(cv::mean(grey(lamp_off))[0], 0.8 * cv::mean(grey(normal))[0]);
}

TEST(SimRender, AutoGainRecoversFromDimLight) {
  sim::Scenario s = ideal();
  s.light_gain = 0.5;
  s.effects.auto_gain = true;
  sim::WorldRenderer r(lab(), mirror(), {640, 480}, s);
  cv::Mat first, later;
  r.renderRaw(kPose, 0.0, first);
  for (int i = 1; i < 20; ++i) r.renderRaw(kPose, i / 15.0, later);
  EXPECT_GT(r.currentGain(), 1.5);
  EXPECT_GT(cv::mean(grey(later))[0], 1.3 * cv::mean(grey(first))[0]);
}

TEST(SimRender, EquirectLooksAheadInItsCentreColumn) {
  sim::WorldRenderer r(lab(), mirror(), {640, 480}, ideal());
  cv::Mat equi, pano;
  r.renderEquirect(kPose, 0.0, {720, 360}, equi);
  ASSERT_EQ(equi.size(), cv::Size(720, 360));
  // Equirect column 360 (ahead) at the horizon vs panorama column 0.
  dsp::PanoramaSpec horizon;
  horizon.width = 720;
  horizon.height = 1;
  horizon.elevation_top_deg = 0.25;
  horizon.elevation_bottom_deg = -0.25;
  r.renderPanorama(kPose, 0.0, horizon, pano);
  // Equirect runs left-to-right = turning right; the panorama to the left.
  cv::Mat row = equi.row(179).clone();
  cv::Mat flipped;
  cv::flip(row, flipped, 1);
  cv::Mat rolled;
  cv::hconcat(flipped.colRange(359, 720), flipped.colRange(0, 359), rolled);
  cv::Mat d;
  cv::absdiff(grey(rolled), grey(pano), d);
  EXPECT_LT(cv::mean(d)[0], 12.0);
}

}  // namespace
