#include "vigil/dsp/anomaly_diff.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdlib>

namespace vigil::dsp {

namespace {

void checkPair(const cv::Mat& live, const cv::Mat& reference) {
  CV_Assert(!live.empty() && live.size() == reference.size() && live.type() == reference.type());
  CV_Assert(live.type() == CV_8UC3 || live.type() == CV_8UC1);
}

}  // namespace

void manhattanDifference(const cv::Mat& live, const cv::Mat& reference, cv::Mat& out) {
  checkPair(live, reference);
  out.create(live.size(), CV_8UC1);
  const int cn = live.channels();
  const int w = live.cols;
  for (int y = 0; y < live.rows; ++y) {
    const std::uint8_t* a = live.ptr<std::uint8_t>(y);
    const std::uint8_t* b = reference.ptr<std::uint8_t>(y);
    std::uint8_t* o = out.ptr<std::uint8_t>(y);
    if (cn == 1) {
      for (int x = 0; x < w; ++x) o[x] = static_cast<std::uint8_t>(std::abs(a[x] - b[x]));
    } else {
      for (int x = 0; x < w; ++x) {
        const int i = 3 * x;
        const int d = std::abs(a[i] - b[i]) + std::abs(a[i + 1] - b[i + 1]) + std::abs(a[i + 2] - b[i + 2]);
        o[x] = static_cast<std::uint8_t>(std::min(d, 255));
      }
    }
  }
}

namespace {

// Cn fixed at compile time so that the inner loop vectorises.
template <int Cn>
void thresholdRows(const cv::Mat& live, const cv::Mat& reference, int threshold, cv::Mat& mask) {
  const int w = live.cols;
  for (int y = 0; y < live.rows; ++y) {
    const std::uint8_t* a = live.ptr<std::uint8_t>(y);
    const std::uint8_t* b = reference.ptr<std::uint8_t>(y);
    std::uint8_t* o = mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      int d = 0;
      for (int c = 0; c < Cn; ++c) d += std::abs(a[Cn * x + c] - b[Cn * x + c]);
      o[x] = d > threshold ? 255 : 0;
    }
  }
}

}  // namespace

void DiffDetector::detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) {
  checkPair(live, reference);
  mask.create(live.size(), CV_8UC1);
  // Fused difference + threshold: no intermediate image (the colour
  // threshold may exceed 255, so the unsaturated sum is compared).
  if (live.channels() == 3) {
    thresholdRows<3>(live, reference, params_.threshold, mask);
  } else {
    thresholdRows<1>(live, reference, params_.threshold, mask);
  }
}

}  // namespace vigil::dsp
