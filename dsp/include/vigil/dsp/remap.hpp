#pragma once
// Bilinear lookup-table resampling for the per-frame path.
//
// cv::remap allocates scratch buffers on every call (measured:
// tests/unit/test_no_allocation.cpp caught it), which the control loop must
// not do. This table is built once from float maps (e.g. Unwarper::mapX/Y):
// per output pixel the byte offset of its top-left source tap and 7-bit
// fractional weights, then apply() is a plain gather with integer
// arithmetic and no allocation. applyLuma() fuses colour -> grey (the
// paper's grey conversion, §3.2) into the gather: remap and luma are both
// linear, so this equals grey-then-remap.
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace vigil::dsp {

class BilinearRemap {
 public:
  BilinearRemap() = default;
  // map_x, map_y: CV_32FC1, output-sized; source coordinates of each output
  // pixel (pixel centres at integers). Samples outside the source image give 0.
  // `source_channels` (1, 3 or 4, 8-bit) and `source_size` fix the frames
  // apply() accepts.
  BilinearRemap(const cv::Mat& map_x, const cv::Mat& map_y, cv::Size source_size, int source_channels);

  bool empty() const { return offsets_.empty(); }
  cv::Size outputSize() const { return output_size_; }
  cv::Size sourceSize() const { return source_size_; }
  int sourceChannels() const { return channels_; }

  // Same channel count as the source. dst is (re)allocated only when its
  // size or type differ.
  void apply(const cv::Mat& src, cv::Mat& dst) const;
  // Grey (CV_8UC1) from a 3- or 4-channel BGR(A) source, or a 1-channel one.
  void applyLuma(const cv::Mat& src, cv::Mat& dst) const;

 private:
  void checkSource(const cv::Mat& src) const;
  void buildLumaTable(const cv::Mat& map_x, const cv::Mat& map_y);
  cv::Size output_size_;
  cv::Size source_size_;
  int channels_ = 0;
  std::size_t source_step_ = 0;           // bytes per source row the table was built for
  std::vector<std::int32_t> offsets_;     // per output pixel; -1 = outside the source
  std::vector<std::uint16_t> fractions_;  // fx | fy << 8, each in [0, 128]
  // The fused luma table: per output pixel the weights of the 16 bytes at
  // [offset, offset + 8) and [offset + step, offset + step + 8), luma folded
  // in (2^15 = 1), so that one output is a 16-element int16 dot product
  // (pmaddwd / vmlal). Pixels outside the source read offset 0 with zero
  // weights; the few whose 8-byte windows would run past the frame's end are
  // listed in luma_tail_ and done tap by tap.
  std::vector<std::int32_t> luma_offsets_;
  std::vector<std::int16_t> luma_weights_;  // 16 per output pixel
  std::vector<std::uint32_t> luma_tail_;
};

}  // namespace vigil::dsp
