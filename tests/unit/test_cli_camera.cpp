// `vigil calibrate-mirror` and `vigil unwarp`, run as the built binary.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli_runner.hpp"
#include "synthetic_mirror.hpp"
#include "test_data.hpp"
#include "vigil/app/camera_config.hpp"
#include "vigil/dsp/mirror_calibration.hpp"

namespace {

namespace fs = std::filesystem;

using vigil::test::expectBadInput;
using vigil::test::RunResult;

RunResult vigil(const std::string& args, const fs::path& dir) {
  return vigil::test::runVigil(args, dir);
}

class CliCamera : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = vigil::test::scratchDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    image_ = dir_ / "mirror.png";
    cv::imwrite(image_.string(), vigil::test::renderSyntheticMirror(ring_, 5));
  }
  fs::path dir_;
  fs::path image_;
  vigil::test::SyntheticRing ring_;
};

TEST_F(CliCamera, CalibrateMirrorPrintsJson) {
  const RunResult r = vigil("calibrate-mirror --in '" + image_.string() + "' --json", dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j.size(), 4u);
  EXPECT_NEAR(j.at("cx").get<double>(), ring_.cx_px, 1.0);
  EXPECT_NEAR(j.at("cy").get<double>(), ring_.cy_px, 1.0);
  EXPECT_NEAR(j.at("r_inner").get<double>(), ring_.r_inner_px, 1.0);
  EXPECT_NEAR(j.at("r_outer").get<double>(), ring_.r_outer_px, 1.0);
  EXPECT_EQ(r.out.rfind("{\"cx\":", 0), 0u) << r.out;  // keys in the documented order

  const RunResult text = vigil("calibrate-mirror --in '" + image_.string() + "'", dir_);
  ASSERT_EQ(text.rc, 0);
  EXPECT_NE(text.out.find("centre"), std::string::npos) << text.out;
}

TEST_F(CliCamera, WrittenCameraFileDrivesUnwarp) {
  const fs::path cam = dir_ / "cam.toml";
  ASSERT_EQ(
      vigil("calibrate-mirror --in '" + image_.string() + "' --write-camera '" + cam.string() + "'", dir_).rc,
      0);
  const auto cfg = vigil::app::loadCameraConfig(cam);
  ASSERT_TRUE(cfg) << cfg.error().message;
  EXPECT_EQ(cfg->image_width, ring_.size.width);
  EXPECT_EQ(cfg->panorama.width, 360);
  EXPECT_EQ(cfg->panorama.height, 64);

  const fs::path pano = dir_ / "pano.png";
  RunResult r = vigil(
      "unwarp --camera '" + cam.string() + "' --in '" + image_.string() + "' --out '" + pano.string() + "'",
      dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  cv::Mat p = cv::imread(pano.string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(p.size(), cv::Size(360, 64));
  EXPECT_EQ(p.channels(), 3);
  r = vigil("unwarp --camera '" + cam.string() + "' --in '" + image_.string() + "' --out '" + pano.string() +
                "' --width 720 --height 128",
            dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(cv::imread(pano.string()).size(), cv::Size(720, 128));
}

TEST_F(CliCamera, BadInputExitsTwoWithOneLine) {
  const std::string cam = (fs::path(VIGIL_SOURCE_DIR) / "config/cameras/catadioptric-example.toml").string();
  const std::string in = image_.string();
  const std::string out = (dir_ / "p.png").string();
  expectBadInput(vigil("calibrate-mirror --in '" + (dir_ / "missing.png").string() + "'", dir_),
                 "missing.png");
  std::ofstream(dir_ / "empty.png").close();
  expectBadInput(vigil("calibrate-mirror --in '" + (dir_ / "empty.png").string() + "'", dir_), "empty.png");
  cv::imwrite((dir_ / "flat.png").string(), cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)));
  expectBadInput(vigil("calibrate-mirror --in '" + (dir_ / "flat.png").string() + "' --json", dir_), "rim");
  expectBadInput(vigil("calibrate-mirror", dir_), "--in");

  // The example camera file is for 1280x960, the synthetic image is 640x480.
  expectBadInput(vigil("unwarp --camera '" + cam + "' --in '" + in + "' --out '" + out + "'", dir_),
                 "1280x960");
  expectBadInput(
      vigil("unwarp --camera '" + (dir_ / "none.toml").string() + "' --in '" + in + "' --out '" + out + "'",
            dir_),
      "none.toml");
  std::ofstream(dir_ / "bad.toml") << "[camera]\nmodel = \"catadioptric\"\nimage_width = 640\nimage_height = "
                                      "480\n[camera.mirror]\ncx = 1\n";
  expectBadInput(
      vigil("unwarp --camera '" + (dir_ / "bad.toml").string() + "' --in '" + in + "' --out '" + out + "'",
            dir_),
      "bad.toml:5");
  const fs::path good = dir_ / "good.toml";
  ASSERT_EQ(vigil("calibrate-mirror --in '" + in + "' --write-camera '" + good.string() + "'", dir_).rc, 0);
  const std::string base = "unwarp --camera '" + good.string() + "' --in '" + in + "' --out '" + out + "'";
  expectBadInput(vigil(base + " --width 4", dir_), "--width");
  expectBadInput(vigil(base + " --height 0", dir_), "--height");
  expectBadInput(vigil(base + " --width abc", dir_), "--width");
  expectBadInput(vigil("unwarp --camera '" + good.string() + "' --in '" + (dir_ / "empty.png").string() +
                           "' --out '" + out + "'",
                       dir_),
                 "empty.png");
  expectBadInput(vigil("unwarp --camera '" + good.string() + "' --in '" + in + "' --out '" +
                           (dir_ / "no/such/dir/p.png").string() + "'",
                       dir_),
                 "p.png");
  expectBadInput(vigil("unwarp --camera '" + good.string() + "' --in '" + in + "' --out '" +
                           (dir_ / "p.unknownext").string() + "'",
                       dir_),
                 "p.unknownext");
}

// The command gives what the library gives on a real image.
TEST_F(CliCamera, RealImageMatchesTheLibrary) {
  VIGIL_REQUIRE_SHARED_DATA(dir, "omnidir-catadioptric-indoor");
  const fs::path img = dir / "3.jpg";
  const RunResult r = vigil("calibrate-mirror --json --in '" + img.string() + "'", dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  const auto cal = vigil::dsp::calibrateMirror(cv::imread(img.string(), cv::IMREAD_COLOR));
  ASSERT_TRUE(cal);
  EXPECT_NEAR(j.at("cx").get<double>(), cal->cx_px, 1e-3);
  EXPECT_NEAR(j.at("cy").get<double>(), cal->cy_px, 1e-3);
  EXPECT_NEAR(j.at("r_outer").get<double>(), cal->r_outer_px, 1e-3);
}

}  // namespace
