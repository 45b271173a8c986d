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
  cv::Size output_size_;
  cv::Size source_size_;
  int channels_ = 0;
  std::size_t source_step_ = 0;            // bytes per source row the table was built for
  std::vector<std::int32_t> offsets_;      // per output pixel; -1 = outside the source
  std::vector<std::uint16_t> fractions_;   // fx | fy << 8, each in [0, 128]
};

}  // namespace vigil::dsp
