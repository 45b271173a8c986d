// `vigil stereo`, run as the built binary: the disparity image of a shifted
// texture, Middlebury Tsukuba through the tool, --no-fill, and bad input.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli_runner.hpp"
#include "test_data.hpp"

namespace {

namespace fs = std::filesystem;
using vigil::test::expectBadInput;
using vigil::test::RunResult;
using vigil::test::runVigil;

class CliStereo : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = vigil::test::scratchDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    cv::Mat noise(48, 160, CV_8UC3);
    cv::RNG rng(3);
    rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(noise, left_, cv::Size(0, 0), 1.0);
    cv::normalize(left_, left_, 0, 255, cv::NORM_MINMAX);
    right_ = cv::Mat(left_.size(), left_.type(), cv::Scalar::all(0));
    left_.colRange(kShift, left_.cols).copyTo(right_.colRange(0, left_.cols - kShift));  // right(x) = left(x + d)
    left_path_ = write("left.png", left_);
    right_path_ = write("right.png", right_);
  }
  std::string write(const std::string& name, const cv::Mat& image) const {
    const fs::path p = dir_ / name;
    EXPECT_TRUE(cv::imwrite(p.string(), image)) << p;
    return p.string();
  }
  std::string pair() const { return "--left '" + left_path_ + "' --right '" + right_path_ + "'"; }
  static constexpr int kShift = 6;
  fs::path dir_;
  cv::Mat left_;
  cv::Mat right_;
  std::string left_path_;
  std::string right_path_;
};

TEST_F(CliStereo, WritesScaledDisparity) {
  const std::string out = (dir_ / "disp.png").string();
  const RunResult r = runVigil("stereo " + pair() + " --max-disparity 16 --out '" + out + "' --scale 10", dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const cv::Mat disp = cv::imread(out, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(disp.type(), CV_8UC1);
  ASSERT_EQ(disp.size(), left_.size());
  const cv::Mat inner = disp.colRange(kShift + 4, disp.cols - kShift - 4);
  EXPECT_EQ(cv::countNonZero(inner != kShift * 10), 0);
  // Filled: the left border's occluded pixels are not 0.
  EXPECT_EQ(cv::countNonZero(disp == 0), 0);
}

TEST_F(CliStereo, NoFillWritesZeroAtOcclusions) {
  const std::string out = (dir_ / "disp.png").string();
  const RunResult r =
      runVigil("stereo " + pair() + " --max-disparity 16 --out '" + out + "' --scale 10 --no-fill", dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const cv::Mat disp = cv::imread(out, cv::IMREAD_UNCHANGED);
  // Left pixels x < d have no partner in the right image.
  EXPECT_EQ(cv::countNonZero(disp.colRange(0, kShift - 1)), 0);
  EXPECT_EQ(cv::countNonZero(disp.colRange(kShift + 4, disp.cols - kShift - 4) != kShift * 10), 0);
}

TEST_F(CliStereo, TsukubaThroughTheTool) {
  VIGIL_REQUIRE_SHARED_DATA(data, "middlebury-v2");
  const fs::path scene = data / "tsukuba";
  const std::string out = (dir_ / "tsukuba.png").string();
  const RunResult r = runVigil("stereo --left '" + (scene / "imL.png").string() + "' --right '" +
                                   (scene / "imR.png").string() + "' --max-disparity 15 --out '" + out +
                                   "' --scale 16",
                               dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const cv::Mat disp = cv::imread(out, cv::IMREAD_GRAYSCALE);
  const cv::Mat gt = cv::imread((scene / "groundtruth.png").string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat mask = cv::imread((scene / "nonocc.png").string(), cv::IMREAD_GRAYSCALE);
  cv::Mat diff;
  cv::absdiff(disp, gt, diff);
  const double bad = 100.0 * cv::countNonZero((diff > 16) & (mask == 255)) / cv::countNonZero(mask == 255);
  std::printf("vigil stereo, Tsukuba: %.2f %% bad pixels\n", bad);
  EXPECT_LE(bad, 4.12);
}

TEST_F(CliStereo, BadInput) {
  const std::string out = "--out '" + (dir_ / "d.png").string() + "'";
  expectBadInput(runVigil("stereo --left '" + (dir_ / "missing.png").string() + "' --right '" + right_path_ +
                              "' --max-disparity 8 --scale 1 " + out,
                          dir_),
                 "missing.png");
  const std::string small = write("small.png", left_(cv::Rect(0, 0, 80, 48)));
  expectBadInput(runVigil("stereo --left '" + left_path_ + "' --right '" + small + "' --max-disparity 8 --scale 1 " +
                              out,
                          dir_),
                 "differ in size");
  expectBadInput(runVigil("stereo " + pair() + " --max-disparity 300 --scale 1 " + out, dir_), "--max-disparity");
  expectBadInput(runVigil("stereo " + pair() + " --max-disparity -2 --scale 1 " + out, dir_), "--max-disparity");
  expectBadInput(runVigil("stereo " + pair() + " --max-disparity 8 --scale 0 " + out, dir_), "--scale");
  expectBadInput(runVigil("stereo " + pair() + " --max-disparity 8 --scale -3 " + out, dir_), "--scale");
  expectBadInput(runVigil("stereo " + pair() + " --max-disparity 8 --scale 1 --bogus " + out, dir_), "--bogus");
  expectBadInput(runVigil("stereo " + pair() + " --scale 1 " + out, dir_), "--max-disparity");
}

}  // namespace
