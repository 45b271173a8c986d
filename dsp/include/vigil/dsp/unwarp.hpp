#pragma once
// Unwarp a raw camera frame into the azimuth-elevation panorama through a
// precomputed lookup map (docs/algorithms.md §1.2; paper §3.2).
//
// The map is built once per (camera model, input size, panorama spec); each
// frame is then one bilinear cv::remap with fixed-point maps. Panorama
// conventions: vigil/dsp/panorama.hpp.
#include <opencv2/core.hpp>

#include "vigil/dsp/camera_model.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/dsp/panorama.hpp"

namespace vigil::dsp {

class Unwarper {
 public:
  Unwarper() = default;  // empty; unwarp() must not be called on it

  // Errors: invalid model or input size (see validate() in camera_model.hpp),
  // invalid panorama spec (PanoramaSpec::valid()).
  static Expected<Unwarper> create(const CameraModel& model, cv::Size input_size, const PanoramaSpec& spec);

  // raw: input_size(), any channel count cv::remap supports (grey, BGR, ...).
  // panorama: becomes spec().height x spec().width of raw's type; it is not
  // reallocated when it already has that size and type (the per-frame path).
  // Catadioptric: directions outside the mirror ring [r_inner, r_outer] or
  // outside the image give 0. Equirectangular: azimuth wraps around the seam;
  // elevations beyond the input's range give 0.
  // A raw frame of the wrong size is a programmer error (cv::Exception).
  void unwarp(const cv::Mat& raw, cv::Mat& panorama) const;

  // The float maps (CV_32FC1, panorama-sized): input x, y sampled by each
  // panorama pixel; (-100, -100) marks "no image" (black). Equirectangular:
  // x lies in [0, width); a sample beyond width - 1 interpolates with column 0
  // (the azimuth wraps), which a consumer of these maps must do too.
  const cv::Mat& mapX() const { return map_x_; }
  const cv::Mat& mapY() const { return map_y_; }
  cv::Size inputSize() const { return input_size_; }
  const PanoramaSpec& spec() const { return spec_; }
  bool empty() const { return fixed_xy_.empty(); }

 private:
  cv::Mat map_x_;
  cv::Mat map_y_;
  cv::Mat fixed_xy_;    // CV_16SC2: integer parts
  cv::Mat fixed_frac_;  // CV_16UC1: interpolation table index
  cv::Size input_size_;
  PanoramaSpec spec_;
  int border_mode_ = cv::BORDER_CONSTANT;
  // Equirectangular only: panorama rows above/below the input's elevation
  // range, cleared after the wrapping remap.
  int blank_rows_top_ = 0;
  int blank_rows_bottom_ = 0;
};

}  // namespace vigil::dsp
