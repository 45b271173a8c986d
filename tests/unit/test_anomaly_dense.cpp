// The `dense` anomaly method (paper §4.2): no anomaly on a pure horizontal
// parallax pair, a pasted textured box found, identical images give nothing.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "anomaly_scenes.hpp"
#include "test_data.hpp"
#include "vigil/dsp/anomaly_dense.hpp"

namespace {

using vigil::test::loadStereoPair;
using vigil::test::outside;
using vigil::test::recall;
using vigil::test::StereoPair;
using vigil::test::texture;
using vigil::test::withBox;

using vigil::dsp::DenseAnomalyParams;
using vigil::dsp::DenseStereoDetector;

// The mechanism tests use the parameters these synthetic and Middlebury
// scenes were measured with; the shipped defaults (threshold 60, 7 x 7
// opening) are tuned on the simulated datasets (docs/anomaly.md) and
// checked by `vigil anomaly-eval`.
DenseAnomalyParams syntheticParams() {
  DenseAnomalyParams p;
  p.rgb_threshold = 45;
  p.opening_size = 5;
  return p;
}

DenseStereoDetector makeDetector(const DenseAnomalyParams& params = syntheticParams()) {
  auto d = DenseStereoDetector::create(params);
  EXPECT_TRUE(d.hasValue()) << (d ? "" : d.error().message);
  return std::move(d).value();
}

TEST(DenseAnomaly, IdenticalImagesGiveAnEmptyMask) {
  DenseStereoDetector detector = makeDetector();
  const cv::Mat pano = texture({720, 128}, 1, 1.5);
  cv::Mat mask;
  detector.detect(pano, pano, mask);
  ASSERT_EQ(mask.type(), CV_8UC1);
  ASSERT_EQ(mask.size(), pano.size());
  EXPECT_EQ(cv::countNonZero(mask), 0);
  EXPECT_EQ(detector.name(), "dense");
  EXPECT_EQ(detector.effectiveMaxDisparity(), 32);  // default at 720 px
}

TEST(DenseAnomaly, ShiftedPanoramaIsNotAnomalousButAPastedBoxIs) {
  DenseStereoDetector detector = makeDetector();
  const cv::Mat reference = texture({720, 128}, 2, 1.5);
  // The robot stood a little aside: the live view is the reference shifted.
  cv::Mat live(reference.size(), reference.type());
  const int shift = 9;
  reference.colRange(shift, 720).copyTo(live.colRange(0, 720 - shift));
  reference.colRange(0, shift).copyTo(live.colRange(720 - shift, 720));
  cv::Mat mask;
  detector.detect(live, reference, mask);
  EXPECT_LE(cv::countNonZero(mask), 720 * 128 / 100) << "pure shift flagged";

  const cv::Rect box(300, 40, 60, 48);
  detector.detect(withBox(live, box, 77), reference, mask);
  std::printf("synthetic box: recall %.3f, %d pixels flagged outside\n", recall(mask, box),
              outside(mask, box));
  EXPECT_GE(recall(mask, box), 0.9);
  EXPECT_LE(outside(mask, box), box.area() / 10);
}

TEST(DenseAnomaly, GreyInputWorksToo) {
  DenseStereoDetector detector = makeDetector();
  cv::Mat grey;
  cv::cvtColor(texture({360, 64}, 3, 1.5), grey, cv::COLOR_BGR2GRAY);
  cv::Mat mask;
  detector.detect(grey, grey, mask);
  EXPECT_EQ(cv::countNonZero(mask), 0);
  EXPECT_EQ(detector.effectiveMaxDisparity(), 16);  // default at 360 px
  detector.setMaxDisparity(8);
  detector.detect(grey, grey, mask);
  EXPECT_EQ(detector.effectiveMaxDisparity(), 8);
}

TEST(DenseAnomaly, RejectsBadParameters) {
  DenseAnomalyParams p;
  p.opening_size = 4;
  EXPECT_FALSE(DenseStereoDetector::create(p).hasValue());
  p = {};
  p.rgb_threshold = -1;
  EXPECT_FALSE(DenseStereoDetector::create(p).hasValue());
  p = {};
  p.max_disparity = 400;
  EXPECT_FALSE(DenseStereoDetector::create(p).hasValue());
}

// Requirement: a pure horizontal parallax pair (Middlebury left as the
// reference, right as live) flags at most 1 % as many pixels as are
// non-occluded.
TEST(DenseAnomaly, MiddleburyParallaxPairFlagsAtMostOnePercent) {
  VIGIL_REQUIRE_SHARED_DATA(data, "middlebury-v2");
  for (const char* scene : {"tsukuba", "venus"}) {
    const StereoPair p = loadStereoPair(data / scene);
    DenseStereoDetector detector = makeDetector();
    cv::Mat mask;
    detector.detect(p.right, p.left, mask);
    const double flagged = 100.0 * cv::countNonZero(mask) / cv::countNonZero(p.nonocc == 255);
    std::printf("%s parallax pair: %.2f %% flagged (D = %d)\n", scene, flagged,
                detector.effectiveMaxDisparity());
    EXPECT_LE(flagged, 1.0) << scene;
  }
}

TEST(DenseAnomaly, MiddleburyPastedBoxIsFound) {
  VIGIL_REQUIRE_SHARED_DATA(data, "middlebury-v2");
  const StereoPair p = loadStereoPair(data / "tsukuba");
  DenseStereoDetector detector = makeDetector();
  const cv::Rect box(150, 120, 60, 40);
  cv::Mat mask;
  detector.detect(withBox(p.right, box, 5), p.left, mask);
  std::printf("tsukuba pasted box: recall %.3f, %d pixels flagged outside\n", recall(mask, box),
              outside(mask, box));
  EXPECT_GE(recall(mask, box), 0.9);
}

}  // namespace
