#pragma once
// Patch normalisation (paper §3.2, eq. 1; docs/algorithms.md §1.3):
//   I'(x, y) = (I(x, y) - mu(x, y)) / max(sigma(x, y), sigma_floor)
// with mu, sigma the mean and standard deviation over a window x window
// neighbourhood (17 x 17 in the paper). Azimuth wraps: the window is circular
// in columns. In elevation the window is cut at the first and last row (the
// statistics use only the rows that exist).
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace vigil::dsp {

struct PatchNormaliseParams {
  int window = 17;  // odd, in pixels (paper: 17 x 17)
  // Floor on sigma in grey levels (0..255 input), so that flat walls do not
  // turn sensor noise into unit-variance texture.
  float sigma_floor = 2.0f;
};

// All buffers are allocated in the constructor; apply() does not allocate when
// `out` already has the right size and type.
class PatchNormaliser {
 public:
  PatchNormaliser(int width, int height, PatchNormaliseParams params = {});

  int width() const { return width_; }
  int height() const { return height_; }
  const PatchNormaliseParams& params() const { return params_; }

  // grey: CV_8UC1, height x width. out: CV_32FC1, height x width.
  void apply(const cv::Mat& grey, cv::Mat& out);
  // As apply(), and contrast (CV_32FC1) = max(sigma / (mu + offset), floor)
  // per pixel, from the same window sums (sigma without the sigma floor):
  // a local texture measure that a smooth multiplicative gain leaves as it
  // is (the robust anomaly method's texture term).
  void apply(const cv::Mat& grey, cv::Mat& out, cv::Mat& contrast, float offset, float floor);

 private:
  int width_;
  int height_;
  int half_;
  PatchNormaliseParams params_;
  // Vertical window sums per column, padded circularly by half_ on each side.
  std::vector<std::int32_t> column_sum_;
  std::vector<std::int32_t> column_sum_sq_;
  void run(const cv::Mat& grey, cv::Mat& out, cv::Mat* contrast, float offset, float floor);
  // Prefix sums of the padded column sums, for the horizontal window.
  std::vector<std::int32_t> prefix_sum_;
  std::vector<std::int32_t> prefix_sum_sq_;
};

}  // namespace vigil::dsp
