// Camera files (app/include/vigil/app/camera_config.hpp).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "test_data.hpp"
#include "vigil/app/camera_config.hpp"

namespace {

using vigil::app::CameraConfig;
using vigil::app::formatCameraConfig;
using vigil::app::loadCameraConfig;
using vigil::app::parseCameraConfig;

const char* kMirror = R"(
[camera]
model = "catadioptric"
image_width = 1280
image_height = 960

[camera.mirror]
cx = 630.25
cy = 436
r_inner = 62.5
r_outer = 529.0
elevation_inner_deg = -73.7
elevation_outer_deg = 48.0
forward_angle_deg = 90.0
flip = true

[panorama]
width = 720
height = 128
elevation_top_deg = 35.0
elevation_bottom_deg = -25.0
)";

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto pos = s.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) s.replace(pos, from.size(), to);
  return s;
}

void expectError(const std::string& toml, const std::string& needle, const std::string& line) {
  const auto r = parseCameraConfig(toml, "cam.toml");
  ASSERT_FALSE(r) << "accepted: " << toml;
  EXPECT_NE(r.error().message.find(needle), std::string::npos) << r.error().message;
  EXPECT_EQ(r.error().message.rfind("cam.toml:" + line, 0), 0u) << r.error().message;
}

TEST(CameraConfig, ParsesAMirrorCamera) {
  const auto r = parseCameraConfig(kMirror, "cam.toml");
  ASSERT_TRUE(r) << r.error().message;
  const auto& m = std::get<vigil::dsp::CatadioptricModel>(r->model);
  EXPECT_EQ(m.cx_px, 630.25);
  EXPECT_EQ(m.cy_px, 436.0);  // integers are accepted for numbers
  EXPECT_EQ(m.r_outer_px, 529.0);
  EXPECT_TRUE(m.flip);
  EXPECT_TRUE(m.radius_poly.empty());
  EXPECT_EQ(r->image_width, 1280);
  EXPECT_EQ(r->panorama.width, 720);
  EXPECT_EQ(r->panorama.elevation_bottom_deg, -25.0);
}

TEST(CameraConfig, EquirectDefaults) {
  const auto r = parseCameraConfig(
      "[camera]\nmodel = \"equirectangular\"\nimage_width = 1024\nimage_height = 512\n", "e");
  ASSERT_TRUE(r) << r.error().message;
  const auto& e = std::get<vigil::dsp::EquirectModel>(r->model);
  EXPECT_EQ(e, vigil::dsp::EquirectModel{});
  EXPECT_EQ(r->panorama.width, 360);
  EXPECT_EQ(r->panorama.height, 64);
}

TEST(CameraConfig, RoundTripsThroughFormat) {
  auto r = parseCameraConfig(kMirror, "cam.toml");
  ASSERT_TRUE(r);
  CameraConfig cfg = *r;
  auto& m = std::get<vigil::dsp::CatadioptricModel>(cfg.model);
  m.cx_px = 630.1501745909477;
  m.radius_poly = {282.5, 3.1234567890123, -0.0012, 1e-7};
  const std::string text = formatCameraConfig(cfg);
  const auto back = parseCameraConfig(text, "formatted");
  ASSERT_TRUE(back) << back.error().message << "\n" << text;
  EXPECT_TRUE(*back == cfg) << text;

  CameraConfig eq;
  vigil::dsp::EquirectModel e;
  e.forward_column_frac = 0.25;
  e.azimuth_increases_right = false;
  e.elevation_top_deg = 80.0;
  eq.model = e;
  eq.image_width = 2048;
  eq.image_height = 1024;
  const auto back2 = parseCameraConfig(formatCameraConfig(eq), "formatted");
  ASSERT_TRUE(back2) << back2.error().message;
  EXPECT_TRUE(*back2 == eq);
}

TEST(CameraConfig, ErrorsNameTheFileTheKeyAndTheLine) {
  // Line numbers: kMirror starts with a newline, so "[camera]" is line 2, "cx" line 8.
  expectError(replace(kMirror, "cx = 630.25", "cz = 630.25"), "unknown key 'camera.mirror.cz'", "8");
  expectError(replace(kMirror, "cx = 630.25\n", ""), "missing required key 'cx'", "7");
  expectError(replace(kMirror, "r_outer = 529.0", "r_outer = \"big\""),
              "'camera.mirror.r_outer' must be a number", "11");
  expectError(replace(kMirror, "flip = true", "flip = 1"), "'camera.mirror.flip' must be true or false",
              "15");
  expectError(replace(kMirror, "image_width = 1280", "image_width = 1280.5"),
              "'camera.image_width' must be an integer", "4");
  expectError(replace(kMirror, "\"catadioptric\"", "\"fisheye\""), "camera.model must be", "3");
  expectError(replace(kMirror, "r_inner = 62.5", "r_inner = 600"), "r_outer", "7");
  expectError(replace(kMirror, "width = 720", "width = 4"), "'panorama.width' must be an integer >= 8", "18");
  expectError(replace(kMirror, "elevation_top_deg = 35.0", "elevation_top_deg = -35.0"),
              "elevation_top_deg must exceed", "20");
  expectError(replace(kMirror, "[panorama]", "[panorama]\nwdth = 3"), "unknown key 'panorama.wdth'", "18");
  expectError(replace(kMirror, "flip = true", "flip = true\nflip = false"), "",
              "16");  // TOML syntax: redefinition
  expectError(replace(kMirror, "[camera.mirror]", "[camera.equirect]\n[camera.mirror]"),
              "[camera.equirect] given", "7");
  expectError("[camera]\nmodel = \"catadioptric\"\nimage_width = 640\nimage_height = 480\n",
              "missing required table [camera.mirror]", "1");
  const auto none = parseCameraConfig("", "empty.toml");
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("[camera]"), std::string::npos) << none.error().message;
}

TEST(CameraConfig, LoadsFilesAndNamesMissingOnes) {
  const auto dir = vigil::test::scratchDir("camera_config");
  const auto path = dir / "cam.toml";
  std::ofstream(path) << kMirror;
  const auto r = loadCameraConfig(path);
  ASSERT_TRUE(r) << r.error().message;
  const auto missing = loadCameraConfig(dir / "nope.toml");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("nope.toml"), std::string::npos);
}

TEST(CameraConfig, ShippedCameraFilesLoad) {
  const std::filesystem::path dir = std::filesystem::path(VIGIL_SOURCE_DIR) / "config" / "cameras";
  const auto cat = loadCameraConfig(dir / "catadioptric-example.toml");
  ASSERT_TRUE(cat) << cat.error().message;
  EXPECT_TRUE(std::holds_alternative<vigil::dsp::CatadioptricModel>(cat->model));
  EXPECT_EQ(cat->image_width, 1280);
  const auto eq = loadCameraConfig(dir / "equirect-360.toml");
  ASSERT_TRUE(eq) << eq.error().message;
  EXPECT_TRUE(std::holds_alternative<vigil::dsp::EquirectModel>(eq->model));
  EXPECT_EQ(eq->image_width, 1024);
}

}  // namespace
