#include "vigil/dsp/anomaly_detector.hpp"

#include <cmath>
#include <cstring>
#include <numbers>

namespace vigil::dsp {

int liveShiftColumns(double theta_delta_rad, int width) {
  return static_cast<int>(std::lround(-theta_delta_rad * width / (2.0 * std::numbers::pi)));
}

void rollColumns(const cv::Mat& src, int k, cv::Mat& dst) {
  CV_Assert(src.data != dst.data && src.dims == 2 && src.cols > 0);
  dst.create(src.size(), src.type());
  const int w = src.cols;
  const auto shift = static_cast<std::size_t>(((k % w) + w) % w);
  const auto width = static_cast<std::size_t>(w);
  const std::size_t pixel = src.elemSize();
  // Two contiguous copies per row: src[0, w - shift) -> dst[shift, w) and
  // src[w - shift, w) -> dst[0, shift).
  for (int y = 0; y < src.rows; ++y) {
    const auto* s = src.ptr<std::uint8_t>(y);
    auto* d = dst.ptr<std::uint8_t>(y);
    std::memcpy(d + shift * pixel, s, (width - shift) * pixel);
    std::memcpy(d, s + (width - shift) * pixel, shift * pixel);
  }
}

}  // namespace vigil::dsp
