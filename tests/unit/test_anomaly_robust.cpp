// The `robust` anomaly method (docs/anomaly.md "Robust"): lighting changes
// since teaching (a global gain, a smooth ramp, a lamp's soft-edged region)
// give an empty mask where `dense` flags much; a pasted textured box is still
// found; pure parallax is not anomalous; with two bracketing references only
// what differs from both is flagged; no allocation per frame.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "allocation_counter.hpp"
#include "anomaly_scenes.hpp"
#include "test_data.hpp"
#include "vigil/dsp/anomaly_dense.hpp"
#include "vigil/dsp/anomaly_factory.hpp"
#include "vigil/dsp/anomaly_robust.hpp"

namespace {

using vigil::test::loadStereoPair;
using vigil::test::outside;
using vigil::test::recall;
using vigil::test::StereoPair;
using vigil::test::texture;
using vigil::test::withBox;

using vigil::dsp::DenseStereoDetector;
using vigil::dsp::RobustAnomalyParams;
using vigil::dsp::RobustStereoDetector;

constexpr int kW = 720;
constexpr int kH = 128;

RobustStereoDetector makeRobust(const RobustAnomalyParams& params = {}) {
  auto d = RobustStereoDetector::create(params);
  EXPECT_TRUE(d.hasValue()) << (d ? "" : d.error().message);
  return std::move(d).value();
}

DenseStereoDetector makeDense() {
  auto d = DenseStereoDetector::create();
  EXPECT_TRUE(d.hasValue());
  return std::move(d).value();
}

// The view from a little aside: the panorama rolled by `shift` columns.
cv::Mat roll(const cv::Mat& image, int shift) {
  cv::Mat out(image.size(), image.type());
  const int w = image.cols;
  image.colRange(shift, w).copyTo(out.colRange(0, w - shift));
  image.colRange(0, shift).copyTo(out.colRange(w - shift, w));
  return out;
}

// image x gain (per pixel, CV_32FC1) plus sensor noise of sigma 2 levels.
cv::Mat relit(const cv::Mat& image, const cv::Mat& gain, unsigned seed) {
  cv::Mat f;
  image.convertTo(f, CV_32FC3);
  cv::Mat gain3;
  cv::merge(std::vector<cv::Mat>{gain, gain, gain}, gain3);
  f = f.mul(gain3);
  cv::Mat noise(image.size(), CV_32FC3);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 2.0);
  f += noise;
  cv::Mat out;
  f.convertTo(out, CV_8UC3);
  return out;
}

TEST(RobustAnomaly, IdenticalImagesGiveAnEmptyMask) {
  RobustStereoDetector detector = makeRobust();
  const cv::Mat pano = texture({kW, kH}, 1, 1.5);
  cv::Mat mask;
  detector.detect(pano, pano, mask);
  ASSERT_EQ(mask.type(), CV_8UC1);
  ASSERT_EQ(mask.size(), pano.size());
  EXPECT_EQ(cv::countNonZero(mask), 0);
  EXPECT_EQ(detector.name(), "robust");
  EXPECT_EQ(detector.effectiveMaxDisparity(), 32);  // default at 720 px
}

TEST(RobustAnomaly, ShiftedPanoramaIsNotAnomalousButAPastedBoxIs) {
  RobustStereoDetector detector = makeRobust();
  const cv::Mat reference = texture({kW, kH}, 2, 1.5);
  const cv::Mat live = roll(reference, 9);
  cv::Mat mask;
  detector.detect(live, reference, mask);
  EXPECT_EQ(cv::countNonZero(mask), 0) << "pure shift flagged";

  const cv::Rect box(300, 40, 60, 48);
  detector.detect(withBox(live, box, 77), reference, mask);
  std::printf("robust synthetic box: recall %.3f, %d pixels flagged outside\n", recall(mask, box),
              outside(mask, box));
  EXPECT_GE(recall(mask, box), 0.9);
  EXPECT_LE(outside(mask, box), box.area() / 10);
}

// Lighting since teaching: a global gain of 0.6, a horizontal ramp from 1 to
// 0.5, and a lamp switched off over a rectangle (gain 0.35 with soft edges,
// as the simulator's LampRegion), each with sensor noise, each on a 9 px
// parallax. `dense` flags much of it; `robust` gives an empty mask.
TEST(RobustAnomaly, LightingChangesGiveAnEmptyMaskWhereDenseFlagsMuch) {
  const cv::Mat reference = texture({kW, kH}, 3, 1.5);
  const cv::Mat view = roll(reference, 9);
  cv::Mat global(kH, kW, CV_32FC1, cv::Scalar(0.6));
  cv::Mat ramp(kH, kW, CV_32FC1);
  for (int x = 0; x < kW; ++x) ramp.col(x).setTo(1.0 - 0.5 * x / (kW - 1));
  cv::Mat lamp(kH, kW, CV_32FC1, cv::Scalar(1.0));
  lamp(cv::Rect(200, 0, 260, 90)).setTo(0.35);
  cv::GaussianBlur(lamp, lamp, cv::Size(0, 0), 8.0);  // soft edges, ~16 px wide
  struct Case {
    const char* name;
    const cv::Mat* gain;
  };
  RobustStereoDetector robust = makeRobust();
  DenseStereoDetector dense = makeDense();
  unsigned seed = 10;
  for (const Case& c : {Case{"global gain 0.6", &global}, Case{"ramp 1 -> 0.5", &ramp},
                        Case{"lamp off (0.35, soft edges)", &lamp}}) {
    const cv::Mat live = relit(view, *c.gain, seed++);
    cv::Mat robust_mask, dense_mask;
    robust.detect(live, reference, robust_mask);
    dense.detect(live, reference, dense_mask);
    const int robust_flagged = cv::countNonZero(robust_mask);
    const int dense_flagged = cv::countNonZero(dense_mask);
    std::printf("%s: robust flags %d pixels, dense %d (of %d)\n", c.name, robust_flagged, dense_flagged,
                kW * kH);
    EXPECT_EQ(robust_flagged, 0) << c.name;
    EXPECT_GE(dense_flagged, kW * kH / 20) << c.name;
  }
}

// The box is still found in a dimmed scene.
TEST(RobustAnomaly, PastedBoxIsFoundUnderChangedLighting) {
  RobustStereoDetector detector = makeRobust();
  const cv::Mat reference = texture({kW, kH}, 4, 1.5);
  const cv::Rect box(420, 50, 60, 48);
  cv::Mat gain(kH, kW, CV_32FC1, cv::Scalar(0.6));
  const cv::Mat live = relit(withBox(roll(reference, 9), box, 78), gain, 21);
  cv::Mat mask;
  detector.detect(live, reference, mask);
  std::printf("robust box at gain 0.6: recall %.3f, %d pixels flagged outside\n", recall(mask, box),
              outside(mask, box));
  EXPECT_GE(recall(mask, box), 0.9);
  EXPECT_LE(outside(mask, box), box.area() / 10);
}

TEST(RobustAnomaly, BracketedFlagsOnlyWhatDiffersFromBothReferences) {
  RobustStereoDetector detector = makeRobust();
  const cv::Mat scene = texture({kW, kH}, 5, 1.5);
  const cv::Mat reference = scene;
  const cv::Mat other = roll(scene, 14);  // the next reference along the route, further aside
  const cv::Rect object(100, 40, 60, 48);
  // Something in `reference` only (taught with a chair that has since been
  // moved, or a reference misaligned there): the live view agrees with the
  // other reference.
  const cv::Rect only_in_reference(500, 30, 60, 48);
  const cv::Mat reference_with_chair = withBox(reference, only_in_reference, 90);
  const cv::Mat live = withBox(roll(scene, 7), object, 91);

  cv::Mat single, bracketed;
  detector.detect(live, reference_with_chair, single);
  detector.detectBracketed(live, reference_with_chair, other, bracketed);
  const cv::Rect seen_at(only_in_reference.x - 7, only_in_reference.y, only_in_reference.width,
                         only_in_reference.height);
  std::printf(
      "bracketed: new object recall %.3f; reference-only change %d pixels flagged (single reference: %d)\n",
      recall(bracketed, object), cv::countNonZero(bracketed(seen_at)), cv::countNonZero(single(seen_at)));
  EXPECT_GE(recall(bracketed, object), 0.9);
  EXPECT_GT(cv::countNonZero(single(seen_at)), seen_at.area() / 2)
      << "the single-reference test sees the change";
  EXPECT_EQ(cv::countNonZero(bracketed(seen_at)), 0) << "a change against one reference only";
  EXPECT_LE(outside(bracketed, object), object.area() / 10);
}

TEST(RobustAnomaly, SeedsOnlyWhereTheReferencesAgree) {
  const cv::Mat scene = texture({kW, kH}, 5, 1.5);
  const cv::Mat reference = scene;
  // Where the two taught views differ from each other (a near shelf seen
  // 35 cm apart): the other reference has something there the first lacks.
  const cv::Rect disagree(100, 40, 60, 48);
  const cv::Mat other = withBox(roll(scene, 14), disagree, 93);
  const cv::Rect agree(400, 40, 60, 48);
  const cv::Mat live_in_disagreement = withBox(roll(scene, 7), disagree, 94);
  const cv::Mat live_in_agreement = withBox(roll(scene, 7), agree, 94);

  RobustStereoDetector detector = makeRobust();
  cv::Mat disagreement;
  detector.referenceDisagreement(reference, other, disagreement);
  ASSERT_EQ(disagreement.type(), CV_8UC1);
  EXPECT_GT(cv::countNonZero(disagreement(disagree)), disagree.area() / 2);
  EXPECT_EQ(cv::countNonZero(disagreement(agree)), 0);

  cv::Mat mask, given;
  detector.detectBracketed(live_in_agreement, reference, other, mask);
  EXPECT_GE(recall(mask, agree), 0.9);
  detector.detectBracketedGiven(live_in_agreement, reference, other, disagreement, given);
  EXPECT_EQ(cv::countNonZero(mask != given), 0) << "the map given is the one detectBracketed makes";
  // A change there differs from both references, but so would parallax:
  // no seeds inside the disagreement.
  detector.detectBracketed(live_in_disagreement, reference, other, mask);
  EXPECT_EQ(cv::countNonZero(mask(disagree)), 0);
  RobustAnomalyParams off;
  off.agreement_threshold = 0.0;
  RobustStereoDetector without = makeRobust(off);
  without.referenceDisagreement(reference, other, disagreement);
  EXPECT_TRUE(disagreement.empty());
  without.detectBracketed(live_in_disagreement, reference, other, mask);
  EXPECT_GE(recall(mask, disagree), 0.5) << "without the agreement rule it is found";
}

TEST(RobustAnomaly, TheDisagreementOfSomeRowsIsTheWholeMapsThere) {
  // detectBracketed computes the references' disagreement only in the rows
  // where a pixel may seed, on the rows those depend on (the dilation, the
  // window means, the DP's vertical presmoothing): there it must be the
  // whole map bit for bit, whichever rows, at the image's edges too.
  const cv::Mat scene = texture({kW, kH}, 5, 1.5);
  cv::Mat other = withBox(roll(scene, 14), cv::Rect(100, 20, 60, 50), 93);
  other = withBox(other, cv::Rect(300, 60, 80, 60), 96);
  other = withBox(other, cv::Rect(500, 0, 40, 12), 97);
  RobustStereoDetector detector = makeRobust();
  cv::Mat whole, rows;
  detector.referenceDisagreement(scene, other, whole);
  ASSERT_GT(cv::countNonZero(whole), 0);
  for (const auto& [row0, row1] :
       {std::pair{0, kH - 1}, std::pair{0, 0}, std::pair{3, 9}, std::pair{17, 17}, std::pair{22, 75},
        std::pair{66, 70}, std::pair{100, kH - 1}, std::pair{kH - 1, kH - 1}}) {
    detector.referenceDisagreementRows(scene, other, row0, row1, rows);
    ASSERT_EQ(rows.size(), whole.size());
    EXPECT_EQ(cv::countNonZero(rows.rowRange(row0, row1 + 1) != whole.rowRange(row0, row1 + 1)), 0)
        << "rows " << row0 << ".." << row1;
    EXPECT_EQ(cv::countNonZero(rows.rowRange(0, row0)) + cv::countNonZero(rows.rowRange(row1 + 1, kH)), 0)
        << "0 outside rows " << row0 << ".." << row1;
  }
  detector.referenceDisagreementRows(scene, other, 5, 4, rows);  // no rows
  EXPECT_EQ(cv::countNonZero(rows), 0);

  // And so detectBracketed's mask is the one the whole map gives, for
  // objects at any height, beside the disagreement or in it; with colour
  // seeds too (they may seed where the structure does not).
  RobustAnomalyParams colour_seeds;
  colour_seeds.colour_seed_threshold = 1.5;
  colour_seeds.agreed_seed_threshold = 50.0;  // colour alone seeds
  RobustStereoDetector with_colour_seeds = makeRobust(colour_seeds);
  for (RobustStereoDetector* d : {&detector, &with_colour_seeds})
    for (const cv::Rect& object :
         {cv::Rect(400, 40, 60, 48), cv::Rect(110, 60, 60, 40), cv::Rect(290, 50, 30, 30),
          cv::Rect(600, 0, 40, 20), cv::Rect(200, 100, 50, 28), cv::Rect(105, 25, 40, 30)}) {
      const cv::Mat live = withBox(roll(scene, 7), object, 94);
      cv::Mat mask, given;
      d->detectBracketed(live, scene, other, mask);
      d->detectBracketedGiven(live, scene, other, whole, given);
      EXPECT_EQ(cv::countNonZero(mask != given), 0) << "object at " << object;
    }
}

TEST(RobustAnomaly, AnObjectAcrossTheSeamIsOneBlob) {
  // The panorama's last column is next to its first: a small object there
  // is found as it is anywhere else (cut at the border, each part fell
  // short of the seeds: the lab's far walker, 6-7 px wide, crossing the
  // seam; here 0 pixels flagged without the wrap).
  const cv::Mat scene = texture({kW, kH}, 5, 1.5);
  const cv::Mat other = roll(scene, 14);
  const cv::Rect object(357, 44, 6, 10);
  const cv::Mat live = withBox(roll(scene, 7), object, 95);
  RobustStereoDetector detector = makeRobust();
  cv::Mat middle, seam;
  detector.detectBracketed(live, scene, other, middle);
  ASSERT_GE(recall(middle, object), 0.8);
  detector.detectBracketed(roll(live, 360), roll(scene, 360), roll(other, 360), seam);
  std::printf("object of %d px: %d flagged in the middle, %d across the seam\n", object.area(),
              cv::countNonZero(middle), cv::countNonZero(seam));
  EXPECT_GE(cv::countNonZero(seam), cv::countNonZero(middle) * 8 / 10);
  EXPECT_EQ(cv::countNonZero(seam(cv::Rect(20, 0, kW - 40, kH))), 0);
}

TEST(RobustAnomaly, AnUprightBlobNeedsNoSeeds) {
  // A far person scores too little for seeds but is upright; the DP's
  // residue lies along the rows. With seeds out of reach (agreed seed level
  // 50), an upright object is found by its shape alone, also across the
  // seam, and one lying on its side is not.
  const cv::Mat scene = texture({kW, kH}, 5, 1.5);
  const cv::Mat other = roll(scene, 14);
  RobustAnomalyParams params;
  params.agreed_seed_threshold = 50.0;
  RobustStereoDetector detector = makeRobust(params);
  const cv::Rect standing(300, 40, 8, 30);
  const cv::Rect lying(500, 60, 30, 8);
  const cv::Mat live = withBox(withBox(roll(scene, 7), standing, 95), lying, 96);
  cv::Mat mask;
  detector.detectBracketed(live, scene, other, mask);
  EXPECT_GE(recall(mask, standing), 0.8);
  EXPECT_EQ(cv::countNonZero(mask(lying)), 0);
  EXPECT_LE(outside(mask, standing), standing.area() / 2 + 2 * standing.height * 2);
  // The same scene turned so that the standing object straddles the seam.
  cv::Mat seam;
  detector.detectBracketed(roll(live, 304), roll(scene, 304), roll(other, 304), seam);
  EXPECT_EQ(cv::countNonZero(seam), cv::countNonZero(mask)) << "across the seam";
  // Off: nothing (no seeds).
  params.upright_min_aspect = 0.0;
  makeRobust(params).detectBracketed(live, scene, other, mask);
  EXPECT_EQ(cv::countNonZero(mask), 0);
}

TEST(RobustAnomaly, GreyInputWorksToo) {
  RobustStereoDetector detector = makeRobust();
  cv::Mat grey;
  cv::cvtColor(texture({360, 64}, 6, 1.5), grey, cv::COLOR_BGR2GRAY);
  cv::Mat mask;
  detector.detect(grey, grey, mask);
  EXPECT_EQ(cv::countNonZero(mask), 0);
  EXPECT_EQ(detector.effectiveMaxDisparity(), 16);  // default at 360 px
  detector.setMaxDisparity(8);
  detector.detect(grey, grey, mask);
  EXPECT_EQ(detector.effectiveMaxDisparity(), 8);
}

TEST(RobustAnomaly, RejectsBadParameters) {
  auto rejects = [](auto change) {
    RobustAnomalyParams p;
    change(p);
    return !RobustStereoDetector::create(p).hasValue();
  };
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.opening_size = 4; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.score_window = 0; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.normalise.window = 8; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.normalise.sigma_floor = 0.0f; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.structure_threshold = 0.0; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.chroma_threshold = -0.1; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.min_blob_area = -1; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.max_disparity = 400; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.stereo.occlusion_cost = 0; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.grow_threshold = 2.0; }));  // above the seed level
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.min_seed_pixels = 0; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.agreement_threshold = -1.0; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.agreement_dilate = 4; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.agreed_seed_threshold = 0.5; }));  // below growth
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.agreed_min_seed_pixels = 0; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.upright_min_aspect = -1.0; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.upright_min_rows = 0; }));
  EXPECT_TRUE(rejects([](RobustAnomalyParams& p) { p.upright_min_mean = -0.5; }));
  EXPECT_FALSE(rejects([](RobustAnomalyParams&) {}));
}

TEST(RobustAnomaly, RegisteredInTheFactory) {
  auto detector = vigil::dsp::makeAnomalyDetector("robust");
  ASSERT_TRUE(detector.hasValue()) << detector.error().message;
  EXPECT_EQ((*detector)->name(), "robust");
}

TEST(RobustAnomaly, NoAllocationPerFrame) {
  cv::setNumThreads(1);  // as the anomaly task runs OpenCV
  RobustStereoDetector detector = makeRobust();
  const cv::Mat reference = texture({kW, kH}, 7, 1.5);
  const cv::Mat other = roll(reference, 5);
  const cv::Mat live = withBox(roll(reference, 3), cv::Rect(300, 40, 60, 48), 92);
  cv::Mat mask;
  detector.detect(live, reference, mask);
  detector.detectBracketed(live, reference, other, mask);
  const std::uint8_t* mask_data = mask.data;
  {
    vigil::test::AllocationScope scope;
    for (int i = 0; i < 5; ++i) detector.detect(live, reference, mask);
    EXPECT_EQ(scope.count(), 0U) << "detect";
  }
  {
    vigil::test::AllocationScope scope;
    for (int i = 0; i < 5; ++i) detector.detectBracketed(live, reference, other, mask);
    EXPECT_EQ(scope.count(), 0U) << "detectBracketed";
  }
  {
    // The rows of the references' disagreement it computes differ from
    // frame to frame: views of buffers sized once.
    const cv::Mat high = withBox(roll(reference, 3), cv::Rect(100, 4, 40, 20), 93);
    vigil::test::AllocationScope scope;
    for (int i = 0; i < 5; ++i) {
      detector.detectBracketed(high, reference, other, mask);
      detector.detectBracketed(reference, reference, other, mask);  // nothing may seed
      detector.detectBracketed(live, reference, other, mask);
    }
    EXPECT_EQ(scope.count(), 0U) << "detectBracketed, other rows";
  }
  cv::Mat disagreement;
  detector.referenceDisagreement(reference, other, disagreement);
  detector.detectBracketedGiven(live, reference, other, disagreement, mask);
  {
    vigil::test::AllocationScope scope;
    for (int i = 0; i < 5; ++i) {
      detector.referenceDisagreement(reference, other, disagreement);  // a new pair of references
      detector.detectBracketedGiven(live, reference, other, disagreement, mask);
    }
    EXPECT_EQ(scope.count(), 0U) << "referenceDisagreement and detectBracketedGiven";
  }
  EXPECT_EQ(mask.data, mask_data);
}

// Requirement: real parallax without anomalies (Middlebury left as the
// reference, right as live) flags at most 1 % as many pixels as are
// non-occluded.
TEST(RobustAnomaly, MiddleburyParallaxPairFlagsAtMostOnePercent) {
  VIGIL_REQUIRE_SHARED_DATA(data, "middlebury-v2");
  // A stereo pair is not a panorama: its left and right borders do not
  // meet, so the azimuth wrap is off (with it, 1.34 % / 2.87 % flagged
  // along the borders).
  RobustAnomalyParams params;
  params.azimuth_wrap = false;
  for (const char* scene : {"tsukuba", "venus"}) {
    const StereoPair p = loadStereoPair(data / scene);
    RobustStereoDetector detector = makeRobust(params);
    cv::Mat mask;
    detector.detect(p.right, p.left, mask);
    const double flagged = 100.0 * cv::countNonZero(mask) / cv::countNonZero(p.nonocc == 255);
    std::printf("robust, %s parallax pair: %.2f %% flagged (D = %d)\n", scene, flagged,
                detector.effectiveMaxDisparity());
    EXPECT_LE(flagged, 1.0) << scene;
  }
}

TEST(RobustAnomaly, MiddleburyPastedBoxIsPartlyFound) {
  VIGIL_REQUIRE_SHARED_DATA(data, "middlebury-v2");
  const StereoPair p = loadStereoPair(data / "tsukuba");
  RobustAnomalyParams params;
  params.azimuth_wrap = false;  // not a panorama (MiddleburyParallaxPairFlagsAtMostOnePercent)
  RobustStereoDetector detector = makeRobust(params);
  const cv::Rect box(150, 120, 60, 40);
  cv::Mat mask;
  detector.detect(withBox(p.right, box, 5), p.left, mask);
  std::printf("robust, tsukuba pasted box: recall %.3f, %d pixels flagged outside\n", recall(mask, box),
              outside(mask, box));
  // Measured 0.998 with hysteresis (0.62 with the one threshold and the
  // 250 px blob filter before it; dense: 0.97).
  EXPECT_GE(recall(mask, box), 0.95);
  // Outside the box: the 5 x 5 score window grows the blob by up to 2 px
  // (the evaluation's truth ignores a 1 px band), plus what the parallax
  // alone flags here, which MiddleburyParallaxPairFlagsAtMostOnePercent
  // bounds (measured: 265 px within 4 px of the box, 557 beyond, 504 with
  // no box: 0.59 % of the non-occluded pixels).
  const cv::Rect band(box.x - 4, box.y - 4, box.width + 8, box.height + 8);
  cv::Mat alone;
  makeRobust(params).detect(p.right, p.left, alone);
  std::printf("  within 4 px of the box %d, beyond %d, parallax alone %d\n",
              outside(mask, box) - outside(mask, band), outside(mask, band), cv::countNonZero(alone));
  EXPECT_LE(outside(mask, band), cv::countNonZero(alone) + box.area() / 20);
  EXPECT_LE(outside(mask, box) - outside(mask, band), box.area() / 8);
}

}  // namespace
