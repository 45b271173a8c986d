// The evaluation of docs/algorithms.md §8 on a hand-made dataset with known
// answers: normalisation by truth pixels, "ignore" pixels, anomaly-free
// images, environments from meta.json, and the errors datasets.md asks for.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "test_data.hpp"
#include "vigil/app/anomaly_eval.hpp"

namespace {

namespace fs = std::filesystem;

TEST(CountErrors, NormalAnomalousAndIgnored) {
  cv::Mat truth(4, 4, CV_8UC1, cv::Scalar(0));
  truth(cv::Rect(0, 0, 2, 2)).setTo(255);  // 4 anomalous
  truth(cv::Rect(2, 0, 2, 1)).setTo(128);  // 2 ignored
  cv::Mat mask(4, 4, CV_8UC1, cv::Scalar(0));
  mask.at<std::uint8_t>(0, 0) = 255;  // hit
  mask.at<std::uint8_t>(0, 2) = 255;  // on an ignored pixel: counts for neither
  mask.at<std::uint8_t>(3, 3) = 255;  // false positive
  const auto e = vigil::app::countErrors(mask, truth);
  EXPECT_EQ(e.truth_pixels, 4);
  EXPECT_EQ(e.fp, 1);
  EXPECT_EQ(e.fn, 3);
}

class EvalDataset : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = vigil::test::scratchDir(
        "anomaly_eval_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    for (const char* sub : {"ref", "live", "truth"}) fs::create_directories(dir_ / sub);
    cv::Mat ref(32, 64, CV_8UC3, cv::Scalar(100, 100, 100));
    // 0001: a bright 8x8 block (64 truth pixels); diff finds it exactly.
    cv::Mat live = ref.clone();
    live(cv::Rect(10, 10, 8, 8)).setTo(cv::Scalar(250, 250, 250));
    cv::Mat truth(32, 64, CV_8UC1, cv::Scalar(0));
    truth(cv::Rect(10, 10, 8, 8)).setTo(255);
    write("0001", ref, live, truth);
    // 0002: truth says 8x8 but only half of it changed: FN = 32 of 64.
    live = ref.clone();
    live(cv::Rect(30, 10, 4, 8)).setTo(cv::Scalar(250, 250, 250));
    truth.setTo(0);
    truth(cv::Rect(30, 10, 8, 8)).setTo(255);
    write("0002", ref, live, truth);
    // 0003: no anomaly in the truth, but a lighting blotch: a false-alarm image.
    live = ref.clone();
    live(cv::Rect(50, 20, 4, 4)).setTo(cv::Scalar(250, 250, 250));
    truth.setTo(0);
    write("0003", ref, live, truth);
    std::ofstream(dir_ / "meta.json")
        << R"({"images": {"0001": {"environment": "lab"}, "0002": {"environment": "lab"},
                                             "0003": {"environment": "office"}}})";
  }
  void write(const std::string& id, const cv::Mat& ref, const cv::Mat& live, const cv::Mat& truth) {
    cv::imwrite((dir_ / "ref" / (id + ".png")).string(), ref);
    cv::imwrite((dir_ / "live" / (id + ".png")).string(), live);
    cv::imwrite((dir_ / "truth" / (id + ".png")).string(), truth);
  }
  fs::path dir_;
};

TEST_F(EvalDataset, KnownAnswersPerImageAndEnvironment) {
  auto r = vigil::app::evaluateDataset(dir_, "diff");
  ASSERT_TRUE(r) << r.error().message;
  const auto& j = *r;
  EXPECT_EQ(j["method"], "diff");
  ASSERT_EQ(j["images"].size(), 3u);
  EXPECT_EQ(j["images"][0]["truth_pixels"], 64);
  EXPECT_EQ(j["images"][0]["fp"], 0);
  EXPECT_EQ(j["images"][0]["fn"], 0);
  EXPECT_EQ(j["images"][1]["fn"], 32);
  EXPECT_DOUBLE_EQ(j["images"][1]["fn_norm"].get<double>(), 0.5);
  EXPECT_EQ(j["images"][2]["truth_pixels"], 0);
  EXPECT_EQ(j["images"][2]["fp"], 16);
  EXPECT_FALSE(j["images"][2].contains("fp_norm")) << "undefined without truth pixels";
  EXPECT_EQ(j["summary"]["lab"]["n"], 2);
  EXPECT_DOUBLE_EQ(j["summary"]["lab"]["fn_norm_mean"].get<double>(), 0.25);
  EXPECT_EQ(j["summary"]["office"]["n"], 0);
  EXPECT_EQ(j["summary"]["office"]["false_alarm_images"], 1);
  EXPECT_EQ(j["summary"]["all"]["n"], 2);
  EXPECT_EQ(j["summary"]["all"]["false_alarm_images"], 1);
  ASSERT_TRUE(vigil::app::writeEvaluationPlot(dir_ / "fig10.png", {j}));
  EXPECT_FALSE(cv::imread((dir_ / "fig10.png").string()).empty());
}

TEST_F(EvalDataset, MissingOrMismatchedFilesAreNamed) {
  fs::remove(dir_ / "truth" / "0002.png");
  auto r = vigil::app::evaluateDataset(dir_, "diff");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("0002.png"), std::string::npos) << r.error().message;
  cv::imwrite((dir_ / "truth" / "0002.png").string(), cv::Mat(16, 16, CV_8UC1, cv::Scalar(0)));
  r = vigil::app::evaluateDataset(dir_, "diff");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("0002.png"), std::string::npos) << r.error().message;
  EXPECT_FALSE(vigil::app::evaluateDataset(dir_ / "nope", "diff"));
  EXPECT_FALSE(vigil::app::evaluateDataset(dir_, "magic"));
}

// ref2/ (docs/datasets.md): the other bracketing reference. Where it shows
// the object too, robust (which flags only what differs from both) finds
// nothing; without ref2/ it finds the object. A ref2 of another size is named.
TEST(EvalDatasetRef2, PairsWithRef2UseBothReferences) {
  const fs::path dir = vigil::test::scratchDir("anomaly_eval_ref2");
  for (const char* sub : {"ref", "live", "truth"}) fs::create_directories(dir / sub);
  cv::Mat ref(128, 360, CV_8UC3);
  cv::RNG rng(8);
  rng.fill(ref, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(ref, ref, cv::Size(0, 0), 1.5);
  cv::Mat live = ref.clone();
  const cv::Rect box(150, 60, 50, 40);
  live(box).setTo(cv::Scalar(30, 35, 150));
  cv::Mat truth(ref.size(), CV_8UC1, cv::Scalar(0));
  truth(box).setTo(255);
  cv::imwrite((dir / "ref" / "0001.png").string(), ref);
  cv::imwrite((dir / "live" / "0001.png").string(), live);
  cv::imwrite((dir / "truth" / "0001.png").string(), truth);
  auto single = vigil::app::evaluateDataset(dir, "robust");
  ASSERT_TRUE(single) << single.error().message;
  EXPECT_LT((*single)["images"][0]["fn_norm"].get<double>(), 0.5);

  fs::create_directories(dir / "ref2");
  cv::imwrite((dir / "ref2" / "0001.png").string(), live);
  auto bracketed = vigil::app::evaluateDataset(dir, "robust");
  ASSERT_TRUE(bracketed) << bracketed.error().message;
  EXPECT_DOUBLE_EQ((*bracketed)["images"][0]["fn_norm"].get<double>(), 1.0);
  EXPECT_EQ((*bracketed)["images"][0]["fp"], 0);

  cv::imwrite((dir / "ref2" / "0001.png").string(), cv::Mat(16, 16, CV_8UC3, cv::Scalar::all(0)));
  auto bad = vigil::app::evaluateDataset(dir, "robust");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("ref2"), std::string::npos) << bad.error().message;
}

}  // namespace
