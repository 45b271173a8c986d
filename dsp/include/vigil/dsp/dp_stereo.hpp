#pragma once
// Per-scanline dynamic-programming stereo (paper §4.2; Scharstein & Szeliski
// 2002, §4.3): a per-pixel matching cost, a constant occlusion cost, three
// moves (match, left pixel occluded, right pixel occluded) on the
// (x_left, x_right) grid of each row, no inter-scanline consistency.
//
// Convention (Middlebury, docs/algorithms.md): the left image is the
// reference; left pixel x matches right pixel x - d, d in [min_disparity,
// max_disparity]. The anomaly detector uses a symmetric range [-D, D].
//
// Matching cost: Birchfield-Tomasi's sampling-insensitive absolute difference
// per channel (the right sample against the linearly interpolated half-pixel
// neighbourhood of the left pixel), summed over the channels and truncated,
// on images pre-smoothed by a 3x3 Gaussian. A grey image counts its one
// channel three times, so the parameters mean the same on grey and colour.
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/expected.hpp"

namespace vigil::dsp {

struct DpStereoParams {
  int min_disparity = 0;
  int max_disparity = 16;
  // Cost of one unmatched pixel (left or right), in grey levels summed over
  // R, G, B. Tuned on Middlebury Tsukuba + Venus (docs/anomaly.md).
  int occlusion_cost = 16;
  // Truncation of the summed BT cost: one bad pixel never costs more than
  // this, so a few outliers do not push the path into occlusions.
  int truncation = 28;
  // Sigma of the 3x3 Gaussian applied to both images first (0 = none, at
  // most 1.5). It takes sensor noise out of the per-pixel cost; 0.5 is what
  // the Middlebury figures were measured with.
  double presmooth_sigma = 0.5;
};

// The symmetric range [-max_disparity, max_disparity] the anomaly methods
// search (docs/algorithms.md §6: the robot may be left or right of the
// taught path), with the costs of `costs`.
DpStereoParams symmetricRange(const DpStereoParams& costs, int max_disparity);
// The anomaly methods' default bound: width / 22.5, i.e. 16 at 360 px and 32
// at 720 px (about 16 degrees of azimuth), clamped to 1..255.
int defaultAnomalyDisparity(int width);
class DpStereo;
// Rebuilds `stereo` for [-D, D] when D changed (a configuration change, not
// the per-frame path): D = configured_max_disparity, or the default for
// `width` when that is 0. active_max_disparity holds the D it was built with
// (0 = not yet). Throws cv::Exception on costs DpStereo::create rejects.
void ensureSymmetricRange(DpStereo& stereo, int& active_max_disparity, const DpStereoParams& costs,
                          int configured_max_disparity, int width);

// Fills each run of occluded pixels in a row with the smaller (background)
// of the disparities on its two sides, as the Middlebury evaluation expects
// of occlusions; a run at the row's end takes its one neighbour; a row with
// no match at all becomes 0. disparity: CV_16SC1; occluded: CV_8UC1 (255 =
// occluded), same size. Allocation-free.
void fillOcclusionsFromBackground(cv::Mat& disparity, const cv::Mat& occluded);

class DpStereo {
 public:
  // Checks the parameters: max >= min, the range at most 255 wide, costs in
  // 1..1000 and small enough that the int16 path costs cannot overflow.
  static Expected<DpStereo> create(const DpStereoParams& params);

  const DpStereoParams& params() const { return params_; }

  // left, right: CV_8UC3 or CV_8UC1, same size and type, at least 2 columns.
  // disparity: CV_16SC1, d per left pixel (0 where occluded). occluded:
  // CV_8UC1, 255 where the left pixel has no match in the right image.
  // Buffers are allocated on the first call at a size and reused after that.
  // Throws cv::Exception on mismatched inputs.
  void compute(const cv::Mat& left, const cv::Mat& right, cv::Mat& disparity, cv::Mat& occluded);

 private:
  explicit DpStereo(const DpStereoParams& params);
  template <int C>
  void computeGroup(const cv::Mat& left, const cv::Mat& right, int row0, cv::Mat& disparity,
                    cv::Mat& occluded);
  template <int C>
  void prepareGroup(const cv::Mat& image, int row0, bool with_range, std::uint8_t* out, bool reversed);

  DpStereoParams params_;
  int lo_ = 0;  // band of the grid: k = i - j in [lo_, hi_], lo_ <= 0 <= hi_
  int hi_ = 0;
  int nk_ = 0;  // hi_ - lo_ + 1
  int width_ = 0;
  int channels_ = 0;
  int pmax_ = 0;         // cells per anti-diagonal, at most
  int smooth_side_ = 0;  // 3x3 Gaussian side weight, of 256
  // Per 16-row group (one row per vector lane): BT samples of both images,
  // three rotating anti-diagonals of path costs, and the backtrack codes.
  std::vector<std::uint8_t> prep_left_;
  std::vector<std::uint8_t> prep_right_;
  std::vector<std::int16_t> diag_;
  std::vector<std::uint8_t> back_;
  std::vector<std::uint8_t> smooth_row_;
};

}  // namespace vigil::dsp
