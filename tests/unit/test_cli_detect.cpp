// `vigil detect` as a user runs it: a pasted object is found by every
// method, identical images give an empty mask, bad input exits 2; and
// `vigil eval`'s outputs, checked before its run.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli_runner.hpp"
#include "test_data.hpp"

namespace {

namespace fs = std::filesystem;
using vigil::test::expectBadInput;
using vigil::test::runVigil;

cv::Mat scene() {
  cv::Mat img(128, 360, CV_8UC3);
  cv::RNG rng(3);
  rng.fill(img, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(img, img, cv::Size(0, 0), 1.5);
  return img;
}

class CliDetect : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = vigil::test::scratchDir(std::string("cli_detect_") +
                                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
    const cv::Mat ref = scene();
    cv::Mat live = ref.clone();
    // A new object: a dark red suitcase-like block with a lighter band.
    cv::Mat box(40, 50, CV_8UC3, cv::Scalar(30, 35, 150));
    box.rowRange(15, 22).setTo(cv::Scalar(90, 110, 220));
    box.copyTo(live(box_));
    ref_ = (dir_ / "ref.png").string();
    live_ = (dir_ / "live.png").string();
    cv::imwrite(ref_, ref);
    cv::imwrite(live_, live);
  }
  fs::path dir_;
  std::string ref_, live_;
  const cv::Rect box_{150, 60, 50, 40};
};

TEST_F(CliDetect, EveryMethodFindsThePastedObjectAndNothingFarFromIt) {
  for (const char* method : {"diff", "sparse", "dense", "robust"}) {
    const std::string out = (dir_ / (std::string(method) + ".png")).string();
    const auto r = runVigil("detect --ref '" + ref_ + "' --live '" + live_ + "' --method " + method +
                                " --out '" + out + "' --overlay '" + (dir_ / "overlay.png").string() + "'",
                            dir_);
    ASSERT_EQ(r.rc, 0) << method << ": " << r.err;
    const cv::Mat mask = cv::imread(out, cv::IMREAD_UNCHANGED);
    ASSERT_EQ(mask.type(), CV_8UC1) << method;
    ASSERT_EQ(mask.size(), cv::Size(360, 128)) << method;
    const double recall = cv::countNonZero(mask(box_)) / static_cast<double>(box_.area());
    cv::Mat outside = mask.clone();
    outside(cv::Rect(box_.x - 20, box_.y - 20, box_.width + 40, box_.height + 40)).setTo(0);
    EXPECT_GT(recall, 0.5) << method;
    EXPECT_EQ(cv::countNonZero(outside), 0) << method;
    EXPECT_TRUE(fs::exists(dir_ / "overlay.png"));
  }
}

TEST_F(CliDetect, IdenticalImagesGiveAnEmptyMask) {
  const std::string out = (dir_ / "mask.png").string();
  for (const char* method : {"diff", "sparse", "dense", "robust"}) {
    ASSERT_EQ(runVigil("detect --ref '" + ref_ + "' --live '" + ref_ + "' --method " + method + " --out '" +
                           out + "'",
                       dir_)
                  .rc,
              0);
    EXPECT_EQ(cv::countNonZero(cv::imread(out, cv::IMREAD_GRAYSCALE)), 0) << method;
  }
}

// With --ref2 showing the object too (it was there at the other bracketing
// reference), robust flags nothing; without it, the object.
TEST_F(CliDetect, Ref2SuppressesWhatTheOtherReferenceAlsoShows) {
  const std::string out = (dir_ / "mask.png").string();
  const std::string base =
      "detect --ref '" + ref_ + "' --live '" + live_ + "' --method robust --out '" + out + "'";
  ASSERT_EQ(runVigil(base, dir_).rc, 0);
  EXPECT_GT(cv::countNonZero(cv::imread(out, cv::IMREAD_GRAYSCALE)(box_)), box_.area() / 2);
  const auto r = runVigil(base + " --ref2 '" + live_ + "'", dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(cv::countNonZero(cv::imread(out, cv::IMREAD_GRAYSCALE)), 0);
  cv::imwrite((dir_ / "small.png").string(), cv::Mat(16, 16, CV_8UC3, cv::Scalar::all(0)));
  expectBadInput(runVigil(base + " --ref2 '" + (dir_ / "small.png").string() + "'", dir_), "--ref2");
  expectBadInput(runVigil(base + " --ref2 '" + (dir_ / "none.png").string() + "'", dir_), "--ref2");
}

// A stereo pair is not a panorama: with --no-wrap, robust on the real
// Middlebury parallax (left as the reference, right as live) flags at most
// 1 % as many pixels as are non-occluded, as the issue asks of the method
// (test_anomaly_robust measures the same in the library).
TEST_F(CliDetect, NoWrapOnAStereoPairFlagsAtMostOnePercentOfTheParallax) {
  VIGIL_REQUIRE_SHARED_DATA(data, "middlebury-v2");
  for (const char* scene : {"tsukuba", "venus"}) {
    const fs::path d = data / scene;
    const std::string out = (dir_ / (std::string(scene) + ".png")).string();
    const auto r = runVigil("detect --ref '" + (d / "imL.png").string() + "' --live '" +
                                (d / "imR.png").string() + "' --method robust --no-wrap --out '" + out + "'",
                            dir_);
    ASSERT_EQ(r.rc, 0) << r.err;
    const cv::Mat mask = cv::imread(out, cv::IMREAD_UNCHANGED);
    const cv::Mat nonocc = cv::imread((d / "nonocc.png").string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(mask.empty() || nonocc.empty());
    const double flagged = 100.0 * cv::countNonZero(mask) / cv::countNonZero(nonocc == 255);
    std::printf("vigil detect --method robust --no-wrap, %s: %.2f %% flagged\n", scene, flagged);
    EXPECT_LE(flagged, 1.0) << scene;
  }
}

TEST_F(CliDetect, BadInputExitsTwoWithOneLine) {
  const std::string out = (dir_ / "mask.png").string();
  const std::string base = "detect --ref '" + ref_ + "' --live '" + live_ + "' --out '" + out + "'";
  expectBadInput(runVigil(base + " --method magic", dir_), "magic");
  expectBadInput(runVigil(base + " --method dense --max-disparity 0", dir_), "--max-disparity");
  expectBadInput(runVigil("detect --ref '" + (dir_ / "none.png").string() + "' --live '" + live_ +
                              "' --method diff --out '" + out + "'",
                          dir_),
                 "none.png");
  cv::imwrite((dir_ / "small.png").string(), cv::Mat(64, 180, CV_8UC3, cv::Scalar::all(9)));
  expectBadInput(runVigil("detect --ref '" + ref_ + "' --live '" + (dir_ / "small.png").string() +
                              "' --method diff --out '" + out + "'",
                          dir_),
                 "differ in size");
  expectBadInput(runVigil("detect --ref '" + ref_ + "' --live '" + live_ + "' --method diff", dir_), "--out");
  expectBadInput(runVigil(base + " --method diff --bogus", dir_), "--bogus");
}

TEST_F(CliDetect, EvalChecksItsOutputsBeforeTheRun) {
  // A one-image dataset (docs/datasets.md): the pasted box is the truth.
  const fs::path ds = dir_ / "dataset";
  for (const char* sub : {"ref", "live", "truth"}) fs::create_directories(ds / sub);
  fs::copy_file(ref_, ds / "ref" / "a.png");
  fs::copy_file(live_, ds / "live" / "a.png");
  cv::Mat truth(128, 360, CV_8UC1, cv::Scalar(0));
  truth(box_).setTo(255);
  cv::imwrite((ds / "truth" / "a.png").string(), truth);
  const std::string json = (dir_ / "eval.json").string();
  const auto ok = runVigil("eval --dataset '" + ds.string() + "' --method diff --json '" + json + "'", dir_);
  ASSERT_EQ(ok.rc, 0) << ok.err;
  ASSERT_TRUE(fs::exists(json));
  fs::remove(json);
  // A JSON in a folder that does not exist: named before the dataset is read
  // (the dataset here does not exist either).
  expectBadInput(runVigil("eval --dataset '" + (dir_ / "none").string() + "' --method diff --json '" +
                              (dir_ / "no-folder" / "eval.json").string() + "'",
                          dir_),
                 "no such folder");
  // A plot that cannot be written: refused before the evaluation, so no JSON
  // was written either (it was written first, the plot refused after the run).
  expectBadInput(runVigil("eval --dataset '" + ds.string() + "' --method diff --json '" + json +
                              "' --plot '" + (dir_ / "fig.jpg").string() + "'",
                          dir_),
                 ".png");
  EXPECT_FALSE(fs::exists(json));
}

}  // namespace
