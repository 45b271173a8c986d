#pragma once
// The `robust` anomaly method (ours, beyond the paper; docs/algorithms.md §6,
// docs/anomaly.md "Robust"). The paper's stated weakness is lighting: a
// dimmed room or a lamp switched off since teaching breaks the dense method's
// colour test. This method keeps the dense method's structure (per-scanline
// DP stereo between the reference, as the left image, and the live panorama,
// symmetric disparity range [-D, D], occlusions ignored, opening) and makes
// every stage invariant to a smooth multiplicative illumination change:
//
//  1. Both images become patch-normalised grey (paper §3.2, eq. 1, with a
//     small window): a gain that is locally constant cancels out.
//  2. dsp::DpStereo matches the two normalised images (its BT cost on them,
//     stored as 8-bit: 128 + z_scale * z).
//  3. Per matched pair a change score: |z_ref - z_live| (structure) plus, for
//     pixels bright enough in both, the L1 distance of their rg chromaticity
//     (colour without brightness, so a grey wall in front of a red suitcase
//     is found while a dimmed wall is not), each divided by its threshold,
//     averaged over a small window; above 1 is a change.
//  4. With two bracketing references (detectBracketed), a live pixel is a
//     change only if it is one against both: what the robot's view differs
//     by from one reference alone (a misaligned reference, the far side of
//     a depth edge) is not an anomaly.
//  5. A morphological opening and a minimum connected-blob area, so that an
//     anomaly-free frame gives an empty mask (a false-alarm image is any
//     flagged pixel).
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/anomaly_detector.hpp"
#include "vigil/dsp/dp_stereo.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/dsp/patch_normalise.hpp"

namespace vigil::dsp {

struct RobustAnomalyParams {
  // Disparity bound D in pixels either way; 0 = width / 22.5 at the first
  // detect(), as the dense method (32 at 720 px).
  int max_disparity = 0;
  // Patch normalisation of the grey images before matching and scoring.
  // Window: small, because a window straddling a depth edge sees different
  // surfaces from the two viewpoints. Floor: sensor noise on flat walls must
  // not become unit-variance texture.
  PatchNormaliseParams normalise{.window = 9, .sigma_floor = 4.0f};
  // 8-bit levels per unit of normalised intensity in the images the DP
  // matches (128 + z_scale * z, saturated): +-5 sigma fit in 0..255.
  double z_scale = 24.0;
  // The DP on the normalised images (min/max disparity are set from
  // max_disparity). Costs are in the DP's units: 3 x levels of the 8-bit
  // normalised image (grey counts its one channel three times).
  DpStereoParams stereo{
      .min_disparity = 0, .max_disparity = 0, .occlusion_cost = 60, .truncation = 60, .presmooth_sigma = 0.5};
  // Structure change: |z_ref - z_live| of a matched pair at which the score
  // reaches 1.
  double structure_threshold = 1.5;
  // Colour change: L1 distance of the rg chromaticities (r = R / (R+G+B),
  // g = G / (R+G+B), in 0..2) at which the score reaches 1; 0 = no colour
  // term. Only pixels whose R+G+B is at least chroma_min_sum in both images
  // count: chromaticity of dark pixels is noise.
  double chroma_threshold = 0.16;
  int chroma_min_sum = 150;
  // Shade change: |shade_ref - shade_live| at which the score reaches 1,
  // shade = grey / (its mean over shade_window x shade_window, at least
  // shade_mean_floor); 0 = no shade term. The window is wide so that a lamp's
  // soft edge is smooth across it.
  double shade_threshold = 0.0;
  int shade_window = 41;
  double shade_mean_floor = 16.0;
  // Side of the square window the score is averaged over (odd, 1 = none).
  int score_window = 5;
  // Opening of the change mask (odd, 1 = none), then blobs (8-connected)
  // with fewer pixels than min_blob_area are dropped (0 = keep all).
  int opening_size = 5;
  int min_blob_area = 250;
};

class RobustStereoDetector final : public AnomalyDetector {
 public:
  // Checks the parameters (ranges in the comments above, the DP costs as
  // DpStereo::create).
  static Expected<RobustStereoDetector> create(const RobustAnomalyParams& params = {});

  std::string_view name() const override { return "robust"; }
  // live, reference: CV_8UC3 or CV_8UC1, same size and type, at least
  // normalise.window columns. mask: CV_8UC1, live coordinates, 255 =
  // anomalous.
  void detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) override;
  // As detect(), flagging only what differs from both references.
  void detectBracketed(const cv::Mat& live, const cv::Mat& reference, const cv::Mat& other_reference,
                       cv::Mat& mask) override;
  // Sets D (clamped to 1..255); takes effect at the next detect().
  void setMaxDisparity(int pixels) override;

  const RobustAnomalyParams& params() const { return params_; }
  int effectiveMaxDisparity() const { return active_max_disparity_; }
  // The change score (CV_32FC1, live coordinates, > 1 = change) against the
  // last reference compared, for display and tuning.
  const cv::Mat& score() const { return score_; }

 private:
  RobustAnomalyParams params_;
  DpStereo stereo_;
  int active_max_disparity_ = 0;               // the D stereo_ was built with; 0 = not yet
  std::optional<PatchNormaliser> normaliser_;  // built at the first size
  // Per frame, reused: grey and normalised live image, the same for the
  // reference being compared, the DP's output, the score and the masks.
  cv::Mat grey_;
  cv::Mat z_live_;
  cv::Mat z_ref_;
  cv::Mat z8_live_;
  cv::Mat z8_ref_;
  cv::Mat shade_live_;
  cv::Mat shade_ref_;
  cv::Mat grey_f_;
  cv::Mat mean_f_;
  cv::Mat disparity_;
  cv::Mat occluded_;
  cv::Mat pair_score_;
  cv::Mat score_;
  cv::Mat change_;
  cv::Mat change_other_;
  cv::Mat opened_;
  cv::Mat morph_tmp_;
  std::vector<float> column_sum_;
  std::vector<std::int32_t> blob_stack_;
  std::vector<std::int32_t> blob_pixels_;

  RobustStereoDetector(const RobustAnomalyParams& params, DpStereo stereo);
  void prepare(const cv::Mat& live, const cv::Mat& reference);
  void normalise(const cv::Mat& image, cv::Mat& z, cv::Mat& z8, cv::Mat& shade);
  // The change mask of live against one reference (before cleaning).
  void changeAgainst(const cv::Mat& live, const cv::Mat& reference, cv::Mat& change);
  void clean(cv::Mat& mask);
};

}  // namespace vigil::dsp
