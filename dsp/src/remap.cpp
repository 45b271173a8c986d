#include "vigil/dsp/remap.hpp"

#include <cmath>
#include <stdexcept>

namespace vigil::dsp {

namespace {

constexpr int kFracBits = 7;  // 1/128 pixel: finer than the 1/32 of cv::remap's INTER_BITS
constexpr int kOne = 1 << kFracBits;
constexpr int kWeightShift = 2 * kFracBits;  // the four weights sum to 2^14
std::size_t idx(int i) { return static_cast<std::size_t>(i); }

// BT.601 luma in 8-bit fixed point, as cv::cvtColor's BGR2GRAY uses.
constexpr int kLumaB = 29;
constexpr int kLumaG = 150;
constexpr int kLumaR = 77;  // sum 256

}  // namespace

BilinearRemap::BilinearRemap(const cv::Mat& map_x, const cv::Mat& map_y, cv::Size source_size, int source_channels)
    : output_size_(map_x.size()), source_size_(source_size), channels_(source_channels) {
  if (map_x.type() != CV_32FC1 || map_y.type() != CV_32FC1 || map_x.size() != map_y.size())
    throw std::invalid_argument("BilinearRemap: maps must be CV_32FC1 of one size");
  if (source_channels != 1 && source_channels != 3 && source_channels != 4)
    throw std::invalid_argument("BilinearRemap: source must have 1, 3 or 4 channels");
  if (source_size.width < 2 || source_size.height < 2)
    throw std::invalid_argument("BilinearRemap: source must be at least 2x2");
  source_step_ = idx(source_size.width) * idx(source_channels);
  const std::size_t n = idx(output_size_.area());
  offsets_.assign(n, -1);
  fractions_.assign(n, 0);
  std::size_t i = 0;
  for (int r = 0; r < output_size_.height; ++r) {
    const float* mx = map_x.ptr<float>(r);
    const float* my = map_y.ptr<float>(r);
    for (int c = 0; c < output_size_.width; ++c, ++i) {
      const double x = mx[c];
      const double y = my[c];
      if (!(x >= 0.0 && y >= 0.0 && x <= source_size.width - 1 && y <= source_size.height - 1)) continue;
      int xi = static_cast<int>(std::floor(x));
      int yi = static_cast<int>(std::floor(y));
      int fx = static_cast<int>(std::lround((x - xi) * kOne));
      int fy = static_cast<int>(std::lround((y - yi) * kOne));
      // Keep both taps inside: the last column/row is sampled as the right/
      // bottom tap of its neighbour with full weight.
      if (fx == kOne) { ++xi; fx = 0; }
      if (fy == kOne) { ++yi; fy = 0; }
      if (xi >= source_size.width - 1) { xi = source_size.width - 2; fx = kOne; }
      if (yi >= source_size.height - 1) { yi = source_size.height - 2; fy = kOne; }
      offsets_[i] = static_cast<std::int32_t>(idx(yi) * source_step_ + idx(xi) * idx(source_channels));
      fractions_[i] = static_cast<std::uint16_t>(fx | (fy << 8));
    }
  }
}

void BilinearRemap::checkSource(const cv::Mat& src) const {
  CV_Assert(!empty() && src.depth() == CV_8U && src.channels() == channels_ && src.size() == source_size_ &&
            src.isContinuous());
}

void BilinearRemap::apply(const cv::Mat& src, cv::Mat& dst) const {
  checkSource(src);
  dst.create(output_size_, CV_MAKETYPE(CV_8U, channels_));
  const std::uint8_t* base = src.ptr<std::uint8_t>();
  std::uint8_t* out = dst.ptr<std::uint8_t>();
  const std::size_t n = offsets_.size();
  const auto ch = idx(channels_);
  const std::size_t step = source_step_;
  for (std::size_t i = 0; i < n; ++i) {
    const std::int32_t off = offsets_[i];
    std::uint8_t* o = out + i * ch;
    if (off < 0) {
      for (std::size_t k = 0; k < ch; ++k) o[k] = 0;
      continue;
    }
    const int fx = fractions_[i] & 0xff;
    const int fy = fractions_[i] >> 8;
    const int w00 = (kOne - fx) * (kOne - fy);
    const int w01 = fx * (kOne - fy);
    const int w10 = (kOne - fx) * fy;
    const int w11 = fx * fy;
    const std::uint8_t* p0 = base + off;
    const std::uint8_t* p1 = p0 + step;
    for (std::size_t k = 0; k < ch; ++k) {
      const int v = w00 * p0[k] + w01 * p0[k + ch] + w10 * p1[k] + w11 * p1[k + ch];
      o[k] = static_cast<std::uint8_t>((v + (1 << (kWeightShift - 1))) >> kWeightShift);
    }
  }
}

void BilinearRemap::applyLuma(const cv::Mat& src, cv::Mat& dst) const {
  checkSource(src);
  dst.create(output_size_, CV_8UC1);
  std::uint8_t* out = dst.ptr<std::uint8_t>();
  const std::uint8_t* base = src.ptr<std::uint8_t>();
  const std::size_t n = offsets_.size();
  const std::size_t step = source_step_;
  if (channels_ == 1) {
    apply(src, dst);
    return;
  }
  const auto ch = idx(channels_);
  for (std::size_t i = 0; i < n; ++i) {
    const std::int32_t off = offsets_[i];
    if (off < 0) {
      out[i] = 0;
      continue;
    }
    const int fx = fractions_[i] & 0xff;
    const int fy = fractions_[i] >> 8;
    const int w00 = (kOne - fx) * (kOne - fy);
    const int w01 = fx * (kOne - fy);
    const int w10 = (kOne - fx) * fy;
    const int w11 = fx * fy;
    const std::uint8_t* p0 = base + off;
    const std::uint8_t* p1 = p0 + step;
    auto tap = [&](std::size_t k) {
      return w00 * p0[k] + w01 * p0[k + ch] + w10 * p1[k] + w11 * p1[k + ch];
    };
    // Bilinear per channel (2^14 units), then luma (2^8 units): < 2^31.
    const int v = kLumaB * tap(0) + kLumaG * tap(1) + kLumaR * tap(2);
    out[i] = static_cast<std::uint8_t>((v + (1 << (kWeightShift + 7))) >> (kWeightShift + 8));
  }
}

}  // namespace vigil::dsp
