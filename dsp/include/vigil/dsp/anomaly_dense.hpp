#pragma once
// The `dense` anomaly method (paper §4.2; docs/algorithms.md §6): per-scanline
// DP stereo between the reference (as the left image) and the live panorama,
// epipolar lines taken as horizontal, symmetric disparity range [-D, D]
// because the robot may be left or right of the taught path. A reference
// pixel whose matched live pixel differs by more than a threshold in
// Manhattan RGB distance marks that live pixel anomalous; pixels the DP
// leaves unmatched (occluded) are ignored; a morphological opening removes
// the specks that curved epipolar lines leave.
#include <string_view>

#include <opencv2/core.hpp>

#include "vigil/dsp/anomaly_detector.hpp"
#include "vigil/dsp/dp_stereo.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::dsp {

struct DenseAnomalyParams {
  // Disparity bound D in pixels either way; 0 = from the image width at the
  // first detect(): width / 22.5, i.e. 16 at 360 px and 32 at 720 px (about
  // 16 degrees of azimuth: a lateral offset of ~0.3 m at 1 m range).
  int max_disparity = 0;
  // |dR| + |dG| + |dB| above which a matched pair is anomalous (grey input:
  // 3 |dI|). Measured (tests/unit/test_anomaly_dense.cpp): Middlebury
  // parallax pairs flag 0.40 % (Tsukuba) and 0.00 % (Venus); a pasted box is
  // found at 0.95-0.97 recall. At 60 the recall fell to 0.88.
  // On the simulated datasets (docs/anomaly.md) 45 / 60 / 80 with a 5 x 5
  // opening gave totals lab 2.14 / 1.55 / 1.22, corridor 0.48 / 0.46 /
  // 0.48, office 1.88 / 1.49 / 1.26; 60 with a 7 x 7 opening 0.95 / 0.45 /
  // 1.04, the best of those: the default.
  int rgb_threshold = 60;
  // Side of the square structuring element of the opening (odd, >= 1; 1 =
  // no opening). Removes isolated mismatches along depth edges.
  int opening_size = 7;
  // Costs of the DP, as in DpStereoParams (min/max disparity are set from
  // max_disparity above). The occlusion cost is higher than the Middlebury
  // tuning (16): with two occlusions (80) dearer than a truncated match
  // (28), a new object is matched, at a large colour distance, rather than
  // explained away as an occlusion, which the method ignores.
  DpStereoParams stereo{.min_disparity = 0, .max_disparity = 0, .occlusion_cost = 40, .truncation = 28,
                        .presmooth_sigma = 0.5};
};

class DenseStereoDetector final : public AnomalyDetector {
 public:
  // Checks the parameters (threshold 0..765, odd opening size 1..31, the DP
  // costs as DpStereo::create).
  static Expected<DenseStereoDetector> create(const DenseAnomalyParams& params = {});

  std::string_view name() const override { return "dense"; }
  // live, reference: CV_8UC3 or CV_8UC1, same size and type, >= 2 columns.
  // mask: CV_8UC1, live-image coordinates, 255 = anomalous.
  void detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) override;
  // Sets D (clamped to 1..255); takes effect at the next detect().
  void setMaxDisparity(int pixels) override;

  const DenseAnomalyParams& params() const { return params_; }
  // The disparity (reference pixel x matches live pixel x - d) and occlusion
  // mask of the last detect(), for display and tests.
  const cv::Mat& disparity() const { return disparity_; }
  const cv::Mat& occluded() const { return occluded_; }
  int effectiveMaxDisparity() const { return active_max_disparity_; }

 private:
  DenseStereoDetector(const DenseAnomalyParams& params, DpStereo stereo);

  DenseAnomalyParams params_;
  DpStereo stereo_;
  int active_max_disparity_ = 0;  // the D stereo_ was built with; 0 = not yet
  cv::Mat kernel_;
  cv::Mat disparity_;
  cv::Mat occluded_;
  cv::Mat raw_;
};

}  // namespace vigil::dsp
