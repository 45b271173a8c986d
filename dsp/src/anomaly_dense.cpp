#include "vigil/dsp/anomaly_dense.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <utility>

#include <opencv2/imgproc.hpp>

namespace vigil::dsp {

namespace {

template <int C>
void flagMismatches(const cv::Mat& reference, const cv::Mat& live, const cv::Mat& disparity,
                    const cv::Mat& occluded, int threshold, cv::Mat& raw) {
  raw.setTo(0);
  const int w = reference.cols;
  for (int y = 0; y < reference.rows; ++y) {
    const auto* ref = reference.ptr<std::uint8_t>(y);
    const auto* liv = live.ptr<std::uint8_t>(y);
    const auto* d = disparity.ptr<std::int16_t>(y);
    const auto* occ = occluded.ptr<std::uint8_t>(y);
    auto* out = raw.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      if (occ[x] != 0) continue;  // no correspondence: ignored (§4.2)
      const int xl = x - d[x];
      int dist = 0;
      for (int c = 0; c < C; ++c) dist += std::abs(ref[x * C + c] - liv[xl * C + c]);
      if constexpr (C == 1) dist *= 3;
      if (dist > threshold) out[xl] = 255;
    }
  }
}

}  // namespace

DenseStereoDetector::DenseStereoDetector(const DenseAnomalyParams& params, DpStereo stereo)
    : params_(params),
      stereo_(std::move(stereo)),
      kernel_(cv::getStructuringElement(cv::MORPH_RECT, cv::Size(params.opening_size, params.opening_size))) {
}

Expected<DenseStereoDetector> DenseStereoDetector::create(const DenseAnomalyParams& params) {
  if (params.max_disparity < 0 || params.max_disparity > 255)
    return makeError("max disparity must be in 0..255 (0 = from the width), got " +
                     std::to_string(params.max_disparity));
  if (params.rgb_threshold < 0 || params.rgb_threshold > 765)
    return makeError("RGB threshold must be in 0..765, got " + std::to_string(params.rgb_threshold));
  if (params.opening_size < 1 || params.opening_size > 31 || params.opening_size % 2 == 0)
    return makeError("opening size must be odd, 1..31, got " + std::to_string(params.opening_size));
  // Validate the DP costs at the largest range this detector may be given.
  auto stereo =
      DpStereo::create(symmetricRange(params.stereo, params.max_disparity > 0 ? params.max_disparity : 32));
  if (!stereo) return stereo.error();
  return DenseStereoDetector(params, std::move(stereo).value());
}

void DenseStereoDetector::setMaxDisparity(int pixels) {
  params_.max_disparity = std::clamp(pixels, 1, 255);
}

void DenseStereoDetector::detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) {
  CV_Assert(live.type() == reference.type() && live.size() == reference.size());
  CV_Assert(live.type() == CV_8UC3 || live.type() == CV_8UC1);
  ensureSymmetricRange(stereo_, active_max_disparity_, params_.stereo, params_.max_disparity, live.cols);
  // Reference as the left image (docs/algorithms.md §6): d per reference
  // pixel, its partner at x - d in the live image.
  stereo_.compute(reference, live, disparity_, occluded_);
  raw_.create(live.size(), CV_8UC1);
  if (live.channels() == 3)
    flagMismatches<3>(reference, live, disparity_, occluded_, params_.rgb_threshold, raw_);
  else
    flagMismatches<1>(reference, live, disparity_, occluded_, params_.rgb_threshold, raw_);
  mask.create(live.size(), CV_8UC1);
  if (params_.opening_size > 1)
    cv::morphologyEx(raw_, mask, cv::MORPH_OPEN, kernel_);
  else
    raw_.copyTo(mask);
}

}  // namespace vigil::dsp
