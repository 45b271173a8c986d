#include "vigil/dsp/remap.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#if defined(__SSE2__)
#include <emmintrin.h>
#elif defined(__ARM_NEON)
#include <arm_neon.h>
#endif

namespace vigil::dsp {

namespace {

constexpr int kFracBits = 7;  // 1/128 pixel: finer than the 1/32 of cv::remap's INTER_BITS
constexpr int kOne = 1 << kFracBits;
constexpr int kWeightShift = 2 * kFracBits;  // the four weights sum to 2^14
std::size_t idx(int i) {
  return static_cast<std::size_t>(i);
}

// One output of the fused luma table: the dot product of the 16 bytes at
// p[0..8) and p[step..step+8) with 16 int16 weights (2^15 = 1).
inline std::uint8_t lumaDot(const std::uint8_t* p, std::size_t step, const std::int16_t* w) {
  std::int32_t sum = 0;
#if defined(__SSE2__)
  const __m128i zero = _mm_setzero_si128();
  const __m128i top = _mm_unpacklo_epi8(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)), zero);
  const __m128i bottom = _mm_unpacklo_epi8(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p + step)), zero);
  __m128i acc =
      _mm_add_epi32(_mm_madd_epi16(top, _mm_loadu_si128(reinterpret_cast<const __m128i*>(w))),
                    _mm_madd_epi16(bottom, _mm_loadu_si128(reinterpret_cast<const __m128i*>(w + 8))));
  acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, 0x4E));
  acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, 0xB1));
  sum = _mm_cvtsi128_si32(acc);
#elif defined(__ARM_NEON)
  const int16x8_t top = vreinterpretq_s16_u16(vmovl_u8(vld1_u8(p)));
  const int16x8_t bottom = vreinterpretq_s16_u16(vmovl_u8(vld1_u8(p + step)));
  const int16x8_t w0 = vld1q_s16(w);
  const int16x8_t w1 = vld1q_s16(w + 8);
  int32x4_t acc = vmull_s16(vget_low_s16(top), vget_low_s16(w0));
  acc = vmlal_s16(acc, vget_high_s16(top), vget_high_s16(w0));
  acc = vmlal_s16(acc, vget_low_s16(bottom), vget_low_s16(w1));
  acc = vmlal_s16(acc, vget_high_s16(bottom), vget_high_s16(w1));
  sum = vaddvq_s32(acc);
#else
  for (std::size_t k = 0; k < 8; ++k) sum += p[k] * w[k] + p[k + step] * w[8 + k];
#endif
  return static_cast<std::uint8_t>(std::clamp((sum + (1 << 14)) >> 15, 0, 255));
}

}  // namespace

BilinearRemap::BilinearRemap(const cv::Mat& map_x, const cv::Mat& map_y, cv::Size source_size,
                             int source_channels)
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
      if (fx == kOne) {
        ++xi;
        fx = 0;
      }
      if (fy == kOne) {
        ++yi;
        fy = 0;
      }
      if (xi >= source_size.width - 1) {
        xi = source_size.width - 2;
        fx = kOne;
      }
      if (yi >= source_size.height - 1) {
        yi = source_size.height - 2;
        fy = kOne;
      }
      offsets_[i] = static_cast<std::int32_t>(idx(yi) * source_step_ + idx(xi) * idx(source_channels));
      fractions_[i] = static_cast<std::uint16_t>(fx | (fy << 8));
    }
  }
  buildLumaTable(map_x, map_y);
}

void BilinearRemap::buildLumaTable(const cv::Mat& map_x, const cv::Mat& map_y) {
  const std::size_t n = offsets_.size();
  luma_offsets_.assign(n, 0);
  luma_weights_.assign(n * 16, 0);
  luma_tail_.clear();
  const std::size_t frame_bytes = source_step_ * idx(source_size_.height);
  const auto ch = idx(channels_);
  // Channel weights of luma (BT.601, BGR order) or 1 for a grey source.
  double channel_weight[4] = {1.0, 0.0, 0.0, 0.0};
  if (channels_ >= 3) {
    channel_weight[0] = 0.114;
    channel_weight[1] = 0.587;
    channel_weight[2] = 0.299;
  }
  std::size_t i = 0;
  for (int r = 0; r < output_size_.height; ++r) {
    const float* mx = map_x.ptr<float>(r);
    const float* my = map_y.ptr<float>(r);
    for (int c = 0; c < output_size_.width; ++c, ++i) {
      if (offsets_[i] < 0) continue;
      // Exact (float) fractions: the table is not limited to 1/128 pixel.
      const std::size_t off = idx(offsets_[i]);
      const double x0 = static_cast<double>((off % source_step_) / ch);
      const double y0 = static_cast<double>(off / source_step_);
      const double fx = std::clamp(static_cast<double>(mx[c]) - x0, 0.0, 1.0);
      const double fy = std::clamp(static_cast<double>(my[c]) - y0, 0.0, 1.0);
      const double tap[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
      std::int16_t* w = luma_weights_.data() + i * 16;
      for (std::size_t k = 0; k < ch && k < 3; ++k) {
        w[k] = static_cast<std::int16_t>(std::lround(tap[0] * channel_weight[k] * 32768.0));
        w[k + ch] = static_cast<std::int16_t>(std::lround(tap[1] * channel_weight[k] * 32768.0));
        w[8 + k] = static_cast<std::int16_t>(std::lround(tap[2] * channel_weight[k] * 32768.0));
        w[8 + k + ch] = static_cast<std::int16_t>(std::lround(tap[3] * channel_weight[k] * 32768.0));
      }
      if (off + source_step_ + 8 > frame_bytes) {
        // Would read past the frame: zero weights at offset 0 here, the tap
        // by tap path below fills it in.
        std::fill(w, w + 16, std::int16_t{0});
        luma_tail_.push_back(static_cast<std::uint32_t>(i));
        continue;
      }
      luma_offsets_[i] = offsets_[i];
    }
  }
  // A single weight can round to 32768 (full weight on one grey tap): keep
  // it representable.
  for (auto& w : luma_weights_) w = std::min<std::int16_t>(w, 32767);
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
  const std::size_t n = luma_offsets_.size();
  const std::size_t step = source_step_;
  const std::int32_t* offsets = luma_offsets_.data();
  const std::int16_t* weights = luma_weights_.data();
  for (std::size_t i = 0; i < n; ++i) {
    out[i] = lumaDot(base + offsets[i], step, weights + i * 16);
  }
  const auto ch = idx(channels_);
  for (const std::uint32_t i : luma_tail_) {
    const std::uint8_t* p0 = base + offsets_[i];
    const std::uint8_t* p1 = p0 + step;
    const int fx = fractions_[i] & 0xff;
    const int fy = fractions_[i] >> 8;
    const int w[4] = {(kOne - fx) * (kOne - fy), fx * (kOne - fy), (kOne - fx) * fy, fx * fy};
    auto channel = [&](std::size_t k) {
      return (w[0] * p0[k] + w[1] * p0[k + ch] + w[2] * p1[k] + w[3] * p1[k + ch]) >> (kWeightShift - 8);
    };
    const int v = ch == 1 ? channel(0) * 256 : 29 * channel(0) + 150 * channel(1) + 77 * channel(2);
    out[i] = static_cast<std::uint8_t>(std::clamp((v + (1 << 15)) >> 16, 0, 255));
  }
}

}  // namespace vigil::dsp
