// `vigil icc`, run as the built binary: the shift sign contract on panoramas
// (live = np.roll(ref, k, axis=1) gives shift_deg = +k * 360 / W), raw camera
// images rotated about the calibrated mirror centre (--camera), and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <variant>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli_runner.hpp"
#include "test_data.hpp"
#include "vigil/app/camera_config.hpp"

namespace {

namespace fs = std::filesystem;
using vigil::test::expectBadInput;
using vigil::test::RunResult;
using vigil::test::runVigil;

// np.roll(image, k, axis=1): column c of the result is column c - k of the input.
cv::Mat roll(const cv::Mat& image, int k) {
  cv::Mat out(image.size(), image.type());
  const int w = image.cols;
  for (int c = 0; c < w; ++c) image.col(((c - k) % w + w) % w).copyTo(out.col(c));
  return out;
}

// Angular difference in degrees, wrapped to [-180, 180).
double angleDiff(double a, double b) {
  return std::remainder(a - b, 360.0);
}

// A textured colour panorama: smoothed noise, like indoor clutter at 1 deg/column.
cv::Mat texturedPanorama(int width, int height) {
  cv::Mat noise(height, width, CV_8UC3);
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 1.5, 1.5, cv::BORDER_REFLECT);
  return smooth;
}

class CliIcc : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = vigil::test::scratchDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  std::string write(const std::string& name, const cv::Mat& image) const {
    const fs::path p = dir_ / name;
    EXPECT_TRUE(cv::imwrite(p.string(), image)) << p;
    return p.string();
  }
  nlohmann::json icc(const std::string& args) const {
    const RunResult r = runVigil("icc " + args + " --json", dir_);
    EXPECT_EQ(r.rc, 0) << r.err;
    if (r.rc != 0) return {};
    return nlohmann::json::parse(r.out);
  }
  fs::path dir_;
};

TEST_F(CliIcc, RolledPanoramaGivesThePositiveShift) {
  const cv::Mat ref = texturedPanorama(240, 48);  // 1.5 deg per column
  const std::string ref_path = write("ref.png", ref);
  for (int k : {0, 1, 7, -13, 60, 119, -119, 120}) {
    const std::string live_path = write("live.png", roll(ref, k));
    const auto j = icc("--ref '" + ref_path + "' --live '" + live_path + "'");
    ASSERT_TRUE(j.contains("shift_deg")) << k;
    EXPECT_NEAR(angleDiff(j["shift_deg"].get<double>(), k * 360.0 / 240.0), 0.0, 0.05) << "k = " << k;
    EXPECT_GT(j["score"].get<double>(), 0.9) << k;
    ASSERT_FALSE(j["peaks"].empty());
    EXPECT_DOUBLE_EQ(j["peaks"][0]["shift_deg"].get<double>(), j["shift_deg"].get<double>());
    for (const auto& p : j["peaks"]) EXPECT_LE(p["score"].get<double>(), j["score"].get<double>());
  }
}

TEST_F(CliIcc, GreyAndColourInputsAgree) {
  const cv::Mat ref = texturedPanorama(360, 64);
  cv::Mat ref_grey;
  cv::cvtColor(ref, ref_grey, cv::COLOR_BGR2GRAY);
  const auto colour =
      icc("--ref '" + write("ref.png", ref) + "' --live '" + write("live.png", roll(ref, 25)) + "'");
  const auto grey = icc("--ref '" + write("ref_grey.png", ref_grey) + "' --live '" +
                        write("live_grey.png", roll(ref_grey, 25)) + "'");
  EXPECT_NEAR(colour["shift_deg"].get<double>(), 25.0, 0.05);
  EXPECT_NEAR(grey["shift_deg"].get<double>(), 25.0, 0.05);
}

// --fov keeps only the frontal field of the live image: a shift is still
// found, and a narrow field still finds it on a textured panorama.
TEST_F(CliIcc, FieldOfViewLimitsTheLiveImage) {
  const cv::Mat ref = texturedPanorama(360, 64);
  const std::string ref_path = write("ref.png", ref);
  const std::string live_path = write("live.png", roll(ref, -40));
  for (double fov : {360.0, 180.0, 90.0}) {
    const auto j = icc("--ref '" + ref_path + "' --live '" + live_path + "' --fov " + std::to_string(fov));
    EXPECT_NEAR(j["shift_deg"].get<double>(), -40.0, 0.05) << "fov " << fov;
  }
}

// The paper's setting: raw images of the mirror. Rotating the raw image about
// the calibrated centre by alpha (counter-clockwise as displayed) turns the
// world about the robot; with the camera file's flip (camera looking up into
// the mirror) the panorama moves by -alpha.
TEST_F(CliIcc, RotatedRawImageGivesTheRotationAngle) {
  VIGIL_REQUIRE_SHARED_DATA(data, "omnidir-catadioptric-indoor");
  const fs::path camera = fs::path(VIGIL_SOURCE_DIR) / "config/cameras/catadioptric-example.toml";
  const auto config = vigil::app::loadCameraConfig(camera);
  ASSERT_TRUE(config) << config.error().message;
  const auto* mirror = std::get_if<vigil::dsp::CatadioptricModel>(&config->model);
  ASSERT_NE(mirror, nullptr);
  ASSERT_TRUE(mirror->flip);
  const cv::Mat raw = cv::imread((data / "1.jpg").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(raw.empty());
  const std::string ref_path = write("ref.png", raw);
  const cv::Point2f centre(static_cast<float>(mirror->cx_px), static_cast<float>(mirror->cy_px));
  double worst = 0.0;
  for (double alpha : {-90.0, -67.5, -45.0, -21.3, -5.0, 0.0, 0.7, 12.25, 33.0, 58.6, 77.0, 90.0}) {
    cv::Mat rotated;
    cv::warpAffine(raw, rotated, cv::getRotationMatrix2D(centre, alpha, 1.0), raw.size(), cv::INTER_LINEAR,
                   cv::BORDER_CONSTANT, cv::Scalar::all(0));
    const std::string live_path = write("live.png", rotated);
    const auto j =
        icc("--camera '" + camera.string() + "' --ref '" + ref_path + "' --live '" + live_path + "'");
    ASSERT_TRUE(j.contains("shift_deg")) << alpha;
    const double error = angleDiff(j["shift_deg"].get<double>(), -alpha);
    EXPECT_LE(std::abs(error), 0.5) << "alpha " << alpha << " deg: shift " << j["shift_deg"];
    worst = std::max(worst, std::abs(error));
  }
  std::cout << "icc --camera on rotated raw images: worst |error| " << worst << " deg\n";
}

TEST_F(CliIcc, BadInputExitsTwoWithOneLine) {
  const std::string a = write("a.png", texturedPanorama(360, 64));
  const std::string b = write("b.png", texturedPanorama(180, 64));
  const std::string camera =
      (fs::path(VIGIL_SOURCE_DIR) / "config/cameras/catadioptric-example.toml").string();
  std::ofstream(dir_ / "empty.png").close();
  const std::string empty = (dir_ / "empty.png").string();
  expectBadInput(runVigil("icc --ref '" + a + "' --live '" + (dir_ / "missing.png").string() + "'", dir_),
                 "missing.png");
  expectBadInput(runVigil("icc --ref '" + empty + "' --live '" + a + "'", dir_), "empty.png");
  expectBadInput(runVigil("icc --ref '" + a + "' --live '" + b + "' --json", dir_), "differ in size");
  expectBadInput(runVigil("icc --ref '" + a + "' --live '" + a + "' --fov 0", dir_), "--fov");
  expectBadInput(runVigil("icc --ref '" + a + "' --live '" + a + "' --fov 400", dir_), "--fov");
  expectBadInput(runVigil("icc --ref '" + a + "' --live '" + a + "' --bogus", dir_), "--bogus");
  expectBadInput(runVigil("icc --live '" + a + "'", dir_), "--ref");
  // The camera file is for 1280x960 images.
  expectBadInput(runVigil("icc --camera '" + camera + "' --ref '" + a + "' --live '" + a + "'", dir_),
                 "1280x960");
  expectBadInput(
      runVigil("icc --camera '" + (dir_ / "none.toml").string() + "' --ref '" + a + "' --live '" + a + "'",
               dir_),
      "none.toml");
  std::ofstream(dir_ / "bad.toml") << "[camera]\nmodel = \"fisheye\"\n";
  expectBadInput(
      runVigil("icc --camera '" + (dir_ / "bad.toml").string() + "' --ref '" + a + "' --live '" + a + "'",
               dir_),
      "bad.toml");
}

}  // namespace
