#pragma once
// Plain frame differencing (paper §4, Fig. 5; docs/algorithms.md §6): the
// baseline that fails. Any misalignment between the live and the reference
// panorama (the robot a few centimetres off the taught pose) lights up every
// edge, which is why the stereo-based methods exist. Kept for comparison.
#include <string_view>

#include <opencv2/core.hpp>

#include "vigil/dsp/anomaly_detector.hpp"

namespace vigil::dsp {

// Per-pixel Manhattan distance sum_c |live_c - ref_c| over the channels
// (CV_8UC3: RGB Manhattan as in §4.2; CV_8UC1: the grey difference),
// saturated to 255. out: CV_8UC1, allocated only when its size or type is
// wrong. Throws cv::Exception on mismatched inputs.
void manhattanDifference(const cv::Mat& live, const cv::Mat& reference, cv::Mat& out);

struct DiffParams {
  // A pixel is anomalous when its Manhattan distance exceeds this (summed over
  // the channels: 0..765 for colour, 0..255 for grey). Measured on the
  // simulated datasets (docs/anomaly.md, `vigil anomaly-eval`): every
  // misaligned edge passes any threshold, so the total error falls as the
  // threshold rises, at the cost of recall: 60 / 90 / 120 / 160 gave office
  // totals 63 / 40 / 29 / 20 with false negatives 0.53 / 0.64 / 0.74 / 0.83.
  // 120 is the last step that still finds most of the anomalous pixels in
  // two of the three worlds.
  int threshold = 120;
};

class DiffDetector final : public AnomalyDetector {
 public:
  explicit DiffDetector(DiffParams params = {}) : params_(params) {}
  std::string_view name() const override { return "diff"; }
  const DiffParams& params() const { return params_; }
  // Allocates nothing once `mask` has the right size and type.
  void detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) override;

 private:
  DiffParams params_;
};

}  // namespace vigil::dsp
