// Anomaly detection, differencing baseline and sparse LK (paper §4, §4.1,
// Fig. 5; docs/algorithms.md §6), and the method factory.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "allocation_counter.hpp"
#include "vigil/dsp/anomaly_diff.hpp"
#include "vigil/dsp/anomaly_factory.hpp"
#include "vigil/dsp/anomaly_sparse.hpp"

namespace {

// The mechanism tests use the thresholds these synthetic scenes were built
// for (low-contrast textures); the shipped defaults are tuned on the
// simulated datasets (docs/anomaly.md) and checked by `vigil anomaly-eval`.
constexpr vigil::dsp::DiffParams kSyntheticDiff{.threshold = 40};
vigil::dsp::SparseLkParams syntheticSparse() {
  vigil::dsp::SparseLkParams p;
  p.max_disparity_px = 8.0f;
  p.diff_threshold = 40;
  return p;
}


using namespace vigil::dsp;  // NOLINT(google-build-using-namespace)

constexpr int kW = 720;
constexpr int kH = 128;

// Blurred colour noise: texture at every scale LK looks at.
cv::Mat texture(int w, int h, unsigned seed) {
  cv::RNG rng(seed);
  cv::Mat noise(h, w, CV_8UC3);
  rng.fill(noise, cv::RNG::UNIFORM, cv::Scalar::all(0), cv::Scalar::all(256));
  cv::Mat out;
  cv::GaussianBlur(noise, out, cv::Size(0, 0), 2.0);
  cv::normalize(out, out, 0, 255, cv::NORM_MINMAX);
  return out;
}

// np.roll(img, k, axis=1): the scene seen k columns further left.
cv::Mat roll(const cv::Mat& img, int k) {
  cv::Mat out(img.size(), img.type());
  const int w = img.cols;
  const int s = ((k % w) + w) % w;
  img.colRange(0, w - s).copyTo(out.colRange(s, w));
  if (s > 0) img.colRange(w - s, w).copyTo(out.colRange(0, s));
  return out;
}

const cv::Rect kBox(300, 40, 72, 48);

cv::Mat withBox(const cv::Mat& scene, cv::Rect box, unsigned seed) {
  cv::Mat live = scene.clone();
  texture(box.width, box.height, seed).copyTo(live(box));
  return live;
}

double fraction(const cv::Mat& mask, cv::Rect roi) {
  return static_cast<double>(cv::countNonZero(mask(roi))) / static_cast<double>(roi.area());
}

// Mask pixels farther than (mx, my) outside the box.
int farPixels(const cv::Mat& mask, cv::Rect box, int mx, int my) {
  cv::Mat m = mask.clone();
  const cv::Rect near = cv::Rect(box.x - mx, box.y - my, box.width + 2 * mx, box.height + 2 * my) &
                        cv::Rect(0, 0, mask.cols, mask.rows);
  m(near).setTo(0);
  return cv::countNonZero(m);
}

TEST(DiffDetector, IdenticalImagesGiveAnEmptyMask) {
  const cv::Mat ref = texture(kW, kH, 1);
  DiffDetector diff(kSyntheticDiff);
  cv::Mat mask;
  diff.detect(ref, ref, mask);
  ASSERT_EQ(mask.type(), CV_8UC1);
  ASSERT_EQ(mask.size(), ref.size());
  EXPECT_EQ(cv::countNonZero(mask), 0);
}

TEST(DiffDetector, FlagsAPastedBoxAndNothingElse) {
  const cv::Mat ref = texture(kW, kH, 1);
  const cv::Mat live = withBox(ref, kBox, 99);
  DiffDetector diff(kSyntheticDiff);
  cv::Mat mask;
  diff.detect(live, ref, mask);
  EXPECT_GT(fraction(mask, kBox), 0.8);
  EXPECT_EQ(farPixels(mask, kBox, 0, 0), 0);
}

TEST(DiffDetector, ManhattanDistanceIsSummedOverChannels) {
  cv::Mat a(1, 2, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::Mat b(1, 2, CV_8UC3, cv::Scalar(20, 10, 30));
  b.at<cv::Vec3b>(0, 1) = cv::Vec3b(255, 255, 255);
  cv::Mat d;
  manhattanDifference(a, b, d);
  EXPECT_EQ(d.at<std::uint8_t>(0, 0), 20);
  EXPECT_EQ(d.at<std::uint8_t>(0, 1), 255);  // saturated
  DiffDetector diff({.threshold = 19});
  cv::Mat mask;
  diff.detect(a, b, mask);
  EXPECT_EQ(mask.at<std::uint8_t>(0, 0), 255);
  diff = DiffDetector({.threshold = 20});
  diff.detect(a, b, mask);
  EXPECT_EQ(mask.at<std::uint8_t>(0, 0), 0);
}

TEST(DiffDetector, MismatchedInputsThrow) {
  DiffDetector diff(kSyntheticDiff);
  cv::Mat mask;
  EXPECT_THROW(diff.detect(cv::Mat(4, 4, CV_8UC3), cv::Mat(4, 5, CV_8UC3), mask), cv::Exception);
  EXPECT_THROW(diff.detect(cv::Mat(4, 4, CV_8UC3), cv::Mat(4, 4, CV_8UC1), mask), cv::Exception);
}

TEST(SparseLkDetector, IdenticalImagesGiveAnEmptyMask) {
  const cv::Mat ref = texture(kW, kH, 1);
  SparseLkDetector sparse(syntheticSparse());
  cv::Mat mask;
  sparse.detect(ref, ref, mask);
  ASSERT_EQ(mask.type(), CV_8UC1);
  ASSERT_EQ(mask.size(), ref.size());
  EXPECT_EQ(cv::countNonZero(mask), 0);
  EXPECT_EQ(sparse.gridPoints().size(), 20U * 8U);
}

TEST(SparseLkDetector, FlagsAPastedTexturedBoxAndNothingFarFromIt) {
  const cv::Mat ref = texture(kW, kH, 1);
  const cv::Mat live = withBox(ref, kBox, 99);
  SparseLkDetector sparse(syntheticSparse());
  cv::Mat mask;
  sparse.detect(live, ref, mask);
  const double recall = fraction(mask, kBox);
  EXPECT_GT(recall, 0.8) << "recall " << recall;
  // Within the box's pixels the mask is the difference image, so anything
  // outside the box is a false positive: none at all here.
  EXPECT_EQ(farPixels(mask, kBox, 0, 0), 0);
  int flagged = 0;
  for (std::size_t k = 0; k < sparse.gridPoints().size(); ++k) {
    if (sparse.anomalousPoints()[k] == 0) continue;
    ++flagged;
    const cv::Point2f p = sparse.gridPoints()[k];
    // Flagged points lie on the box or within one LK half-window of it.
    EXPECT_TRUE(cv::Rect(kBox.x - 11, kBox.y - 11, kBox.width + 22, kBox.height + 22).contains(p)) << p;
  }
  EXPECT_GE(flagged, 4);
}

TEST(SparseLkDetector, ToleratesASmallHorizontalShiftWhereDiffFails) {
  // Parallax: the robot slightly off the taught path sees the scene shifted
  // along azimuth (paper §4, Fig. 5).
  const cv::Mat ref = texture(kW, kH, 1);
  for (const int shift : {-3, 2, 4}) {
    const cv::Mat live = roll(ref, shift);
    DiffDetector diff(kSyntheticDiff);
    SparseLkDetector sparse(syntheticSparse());
    cv::Mat diff_mask;
    cv::Mat sparse_mask;
    diff.detect(live, ref, diff_mask);
    sparse.detect(live, ref, sparse_mask);
    const double full = kW * kH;
    EXPECT_GT(cv::countNonZero(diff_mask) / full, 0.3) << "shift " << shift;
    EXPECT_EQ(cv::countNonZero(sparse_mask), 0) << "shift " << shift;
  }
}

TEST(SparseLkDetector, FindsTheBoxUnderParallaxToo) {
  const cv::Mat ref = texture(kW, kH, 1);
  const cv::Mat live = withBox(roll(ref, 3), kBox, 99);
  SparseLkDetector sparse(syntheticSparse());
  cv::Mat mask;
  sparse.detect(live, ref, mask);
  EXPECT_GT(fraction(mask, kBox), 0.7);
  // Next to the box the shifted background differs from the reference, and
  // the dilated region reaches one grid spacing (36 x 16) beyond the flagged
  // points, which may sit on the box's edge: nothing beyond that.
  EXPECT_EQ(farPixels(mask, kBox, 40, 20), 0);
}

TEST(SparseLkDetector, ShiftBeyondTheDisparityBoundIsAnomalous) {
  const cv::Mat ref = texture(kW, kH, 1);
  const cv::Mat live = roll(ref, 6);
  SparseLkDetector sparse(syntheticSparse());
  cv::Mat mask;
  sparse.detect(live, ref, mask);
  EXPECT_EQ(cv::countNonZero(mask), 0);
  sparse.setMaxDisparity(4);
  sparse.detect(live, ref, mask);
  EXPECT_GT(cv::countNonZero(mask), kW * kH / 3);
}

TEST(SparseLkDetector, AnomalyAcrossTheAzimuthSeam) {
  // A box straddling column 0: both halves are found, and points near the
  // seam still track the shifted scene (wrapped LK input).
  const cv::Mat ref = texture(kW, kH, 1);
  cv::Mat live = roll(ref, 3);
  const cv::Mat box = texture(60, 48, 7);
  box.colRange(0, 30).copyTo(live(cv::Rect(kW - 30, 40, 30, 48)));
  box.colRange(30, 60).copyTo(live(cv::Rect(0, 40, 30, 48)));
  SparseLkDetector sparse(syntheticSparse());
  cv::Mat mask;
  sparse.detect(live, ref, mask);
  EXPECT_GT(fraction(mask, cv::Rect(kW - 30, 40, 30, 48)), 0.6);
  EXPECT_GT(fraction(mask, cv::Rect(0, 40, 30, 48)), 0.6);
  // Nothing beyond one grid spacing (plus the edge points) of either half.
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(70, 0, kW - 140, kH))), 0);
  EXPECT_EQ(cv::countNonZero(mask.rowRange(0, 20)) + cv::countNonZero(mask.rowRange(108, kH)), 0);
}

TEST(SparseLkDetector, GreyInputWorks) {
  const cv::Mat ref = texture(kW, kH, 1);
  const cv::Mat live = withBox(ref, kBox, 99);
  cv::Mat ref_grey;
  cv::Mat live_grey;
  cv::cvtColor(ref, ref_grey, cv::COLOR_BGR2GRAY);
  cv::cvtColor(live, live_grey, cv::COLOR_BGR2GRAY);
  SparseLkDetector sparse({.diff_threshold = 15});
  cv::Mat mask;
  sparse.detect(live_grey, ref_grey, mask);
  EXPECT_GT(fraction(mask, kBox), 0.6);
  EXPECT_EQ(farPixels(mask, kBox, 0, 0), 0);
}

TEST(SparseLkDetector, GridScalesWithTheImageSize) {
  const cv::Mat ref = texture(360, 64, 1);
  SparseLkDetector sparse(syntheticSparse());
  cv::Mat mask;
  sparse.detect(ref, ref, mask);
  EXPECT_EQ(sparse.gridPoints().size(), 10U * 4U);
  EXPECT_EQ(cv::countNonZero(mask), 0);
}

TEST(AnomalyDetectors, NoAllocationPerFrame) {
  cv::setNumThreads(1);  // as the anomaly task runs OpenCV
  const cv::Mat ref = texture(kW, kH, 1);
  const cv::Mat live = withBox(roll(ref, 2), kBox, 99);
  DiffDetector diff(kSyntheticDiff);
  SparseLkDetector sparse(syntheticSparse());
  cv::Mat mask;
  for (int i = 0; i < 3; ++i) {
    diff.detect(live, ref, mask);
    sparse.detect(live, ref, mask);
  }
  {
    vigil::test::AllocationScope scope;
    for (int i = 0; i < 10; ++i) diff.detect(live, ref, mask);
    EXPECT_EQ(scope.count(), 0U);
  }
  const std::uint8_t* mask_data = mask.data;
  const std::uint8_t* region_data = sparse.region().data;
  std::uint64_t sparse_allocations = 0;
  {
    vigil::test::AllocationScope scope;
    for (int i = 0; i < 10; ++i) sparse.detect(live, ref, mask);
    sparse_allocations = scope.count();
  }
  EXPECT_EQ(mask.data, mask_data);
  EXPECT_EQ(sparse.region().data, region_data);

  // OpenCV 4.6's pyramid and LK allocate short-lived scratch inside every
  // call (AutoBuffers in pyrDown, copyMakeBorder and the LK invoker, the
  // pyramid vectors in calc, parallel_for_'s context), whatever buffers are
  // handed in. The same calls on their own, with buffers reused the same way,
  // allocate exactly as much: everything else in detect() allocates nothing.
  cv::Mat grey_live;
  cv::Mat grey_ref;
  cv::cvtColor(live, grey_live, cv::COLOR_BGR2GRAY);
  cv::cvtColor(ref, grey_ref, cv::COLOR_BGR2GRAY);
  cv::Mat wrap_live;
  cv::Mat wrap_ref;
  cv::copyMakeBorder(grey_live, wrap_live, 0, 0, 42, 42, cv::BORDER_WRAP);
  cv::copyMakeBorder(grey_ref, wrap_ref, 0, 0, 42, 42, cv::BORDER_WRAP);
  std::vector<cv::Mat> pyr_live;
  std::vector<cv::Mat> pyr_ref;
  std::vector<cv::Point2f> from(sparse.gridPoints());
  std::vector<cv::Point2f> to(from.size());
  std::vector<std::uint8_t> status(from.size());
  std::vector<float> err(from.size());
  auto lk = cv::SparsePyrLKOpticalFlow::create(cv::Size(21, 21), 2);
  const auto lkOnly = [&] {
    cv::buildOpticalFlowPyramid(wrap_ref, pyr_ref, cv::Size(21, 21), 2, true);
    cv::buildOpticalFlowPyramid(wrap_live, pyr_live, cv::Size(21, 21), 2, false);
    lk->calc(pyr_ref, pyr_live, from, to, status, err);
  };
  for (int i = 0; i < 3; ++i) lkOnly();
  std::uint64_t lk_allocations = 0;
  {
    vigil::test::AllocationScope scope;
    for (int i = 0; i < 10; ++i) lkOnly();
    lk_allocations = scope.count();
  }
  EXPECT_EQ(sparse_allocations, lk_allocations);
  EXPECT_LE(sparse_allocations, 10U * 16U);  // 15 per frame measured (OpenCV 4.6, Debian 12)
}

TEST(AnomalyFactory, BuildsTheRegisteredMethods) {
  for (const std::string_view method : anomalyMethods()) {
    auto detector = makeAnomalyDetector(method);
    ASSERT_TRUE(detector) << detector.error().message;
    EXPECT_EQ((*detector)->name(), method);
  }
  ASSERT_GE(anomalyMethods().size(), 2U);
  EXPECT_EQ(anomalyMethods()[0], "diff");
  EXPECT_EQ(anomalyMethods()[1], "sparse");
  ASSERT_GE(anomalyMethods().size(), 3U);
  EXPECT_EQ(anomalyMethods()[2], "dense");
}

TEST(AnomalyFactory, PassesParametersAndDisparity) {
  AnomalyDetectorParams params;
  params.sparse.grid_cols = 10;
  params.max_disparity_px = 4;
  auto detector = makeAnomalyDetector("sparse", params);
  ASSERT_TRUE(detector);
  auto* sparse = dynamic_cast<SparseLkDetector*>(detector->get());
  ASSERT_NE(sparse, nullptr);
  EXPECT_EQ(sparse->params().grid_cols, 10);
  EXPECT_EQ(sparse->params().max_disparity_px, 4.0f);
}

TEST(AnomalyFactory, UnknownMethodIsAnErrorNamingIt) {
  auto detector = makeAnomalyDetector("dens");
  ASSERT_FALSE(detector);
  EXPECT_NE(detector.error().message.find("'dens'"), std::string::npos) << detector.error().message;
  EXPECT_NE(detector.error().message.find("diff, sparse"), std::string::npos) << detector.error().message;
}

}  // namespace
