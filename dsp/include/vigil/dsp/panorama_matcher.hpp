#pragma once
// Patch normalisation + ICC + peak finding on a pair of grey panoramas: the
// orientation measurement of paper §3.2-3.3 as one object, for the `vigil icc`
// tool, calibration checks and tests. The per-frame navigation step uses the
// same pieces directly so that it can correlate one measurement against many
// references.
#include <cstddef>
#include <span>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/icc.hpp"
#include "vigil/dsp/patch_normalise.hpp"

namespace vigil::dsp {

class PanoramaMatcher {
 public:
  PanoramaMatcher(int width, int height, IccMasks masks = {}, PatchNormaliseParams norm = {});

  // grey: CV_8UC1, height x width.
  void setReference(const cv::Mat& grey);
  // Correlates `grey` against the reference; writes the peaks (best first,
  // each refined to sub-column accuracy) and returns how many. Peaks at or
  // below `floor` are not reported.
  std::size_t match(const cv::Mat& grey, std::span<IccPeak> peaks, float floor = 0.0f);

  // The correlation of the last match(), lambda[s] for s = 0..W-1.
  std::span<const float> lambda() const { return lambda_; }
  const Correlator& correlator() const { return correlator_; }

 private:
  PatchNormaliser normaliser_;
  Correlator correlator_;
  ReferenceSpectrum reference_;
  std::vector<float> lambda_;
  cv::Mat normalised_;
};

}  // namespace vigil::dsp
