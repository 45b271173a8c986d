// Unwarp through a lookup map (docs/algorithms.md §1.2; paper §3.2).
#include "vigil/dsp/unwarp.hpp"

#include <algorithm>
#include <cmath>
#include <variant>

#include <opencv2/imgproc.hpp>

namespace vigil::dsp {
namespace {

// Outside the image by more than the bilinear footprint, so that
// BORDER_CONSTANT yields exactly 0.
constexpr float kNoImage = -100.0F;

}  // namespace

Expected<Unwarper> Unwarper::create(const CameraModel& model, cv::Size input_size, const PanoramaSpec& spec) {
  if (!spec.valid())
    return makeError(
        "unwarp: invalid panorama spec (need width >= 8, height >= 1, elevation_top_deg > "
        "elevation_bottom_deg)");
  if (auto ok = validate(model, input_size); !ok) return ok.error();

  Unwarper u;
  u.input_size_ = input_size;
  u.spec_ = spec;
  u.map_x_.create(spec.height, spec.width, CV_32FC1);
  u.map_y_.create(spec.height, spec.width, CV_32FC1);

  if (const auto* cat = std::get_if<CatadioptricModel>(&model)) {
    // Only the mirror ring images the world; inside it is the camera itself,
    // outside it the wall beyond the mirror. Half a pixel of slack keeps the
    // ring edges themselves.
    const double r_lo = cat->r_inner_px - 0.5;
    const double r_hi = cat->r_outer_px + 0.5;
    for (int v = 0; v < spec.height; ++v) {
      const double elevation = spec.elevationDeg(v);
      const double r = radiusAtElevation(*cat, elevation);
      const bool in_ring = r >= r_lo && r <= r_hi;
      auto* mx = u.map_x_.ptr<float>(v);
      auto* my = u.map_y_.ptr<float>(v);
      for (int col = 0; col < spec.width; ++col) {
        if (!in_ring) {
          mx[col] = kNoImage;
          my[col] = kNoImage;
          continue;
        }
        const cv::Point2d p = projectToImage(*cat, spec.azimuthDeg(col), elevation);
        mx[col] = static_cast<float>(p.x);
        my[col] = static_cast<float>(p.y);
      }
    }
    u.border_mode_ = cv::BORDER_CONSTANT;
  } else {
    const auto& eq = std::get<EquirectModel>(model);
    const double w = input_size.width;
    const double h_max = input_size.height - 1;
    u.border_mode_ = cv::BORDER_WRAP;  // azimuth is circular
    for (int v = 0; v < spec.height; ++v) {
      const double elevation = spec.elevationDeg(v);
      double y = projectToImage(eq, input_size, 0.0, elevation).y;
      // Within half a pixel of the input's top/bottom edge: clamp (what
      // BORDER_REPLICATE would do). Further out there is no image; BORDER_WRAP
      // would fetch the other pole, so those rows are cleared after remap.
      const bool outside = y < -0.5 || y > h_max + 0.5;
      if (outside) {
        if (y < 0.0)
          ++u.blank_rows_top_;
        else
          ++u.blank_rows_bottom_;
      }
      y = std::clamp(y, 0.0, h_max);
      auto* mx = u.map_x_.ptr<float>(v);
      auto* my = u.map_y_.ptr<float>(v);
      for (int col = 0; col < spec.width; ++col) {
        double x = projectToImage(eq, input_size, spec.azimuthDeg(col), elevation).x;
        x -= std::floor(x / w) * w;  // into [0, w): keeps the fixed-point range small
        if (x >= w) x = 0.0;
        // kNoImage keeps the float maps truthful for other consumers; the
        // wrapping remap itself fetches something there, cleared below.
        mx[col] = outside ? kNoImage : static_cast<float>(x);
        my[col] = outside ? kNoImage : static_cast<float>(y);
      }
    }
  }
  // Fixed-point maps: remap's fastest bilinear path (1/32 px sub-pixel steps).
  cv::convertMaps(u.map_x_, u.map_y_, u.fixed_xy_, u.fixed_frac_, CV_16SC2, false);
  return u;
}

void Unwarper::unwarp(const cv::Mat& raw, cv::Mat& panorama) const {
  CV_Assert(!empty());
  CV_Assert(raw.size() == input_size_);
  // create() is a no-op when size and type already match: no per-frame allocation.
  panorama.create(spec_.height, spec_.width, raw.type());
  cv::remap(raw, panorama, fixed_xy_, fixed_frac_, cv::INTER_LINEAR, border_mode_, cv::Scalar::all(0));
  if (blank_rows_top_ > 0) panorama.rowRange(0, blank_rows_top_).setTo(cv::Scalar::all(0));
  if (blank_rows_bottom_ > 0)
    panorama.rowRange(spec_.height - blank_rows_bottom_, spec_.height).setTo(cv::Scalar::all(0));
}

}  // namespace vigil::dsp
