#pragma once
// Camera models for the unwarp (docs/algorithms.md §1.2; paper §3.2).
//
// Directions are (azimuth, elevation) in degrees in the robot frame, with the
// panorama's conventions (docs/algorithms.md, "Coordinates and conventions"):
// azimuth 0 is straight ahead and increases to the robot's LEFT
// (counter-clockwise seen from above); elevation 0 is the horizon, positive up.
#include <variant>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/expected.hpp"

namespace vigil::dsp {

// A camera looking along the axis of a rotationally symmetric mirror. The
// image of a direction lies on the ray from the centre at an image angle set by
// its azimuth, at a radius set by its elevation. With the equiangular mirror of
// Chahl & Srinivasan (the paper's mirror) the radius is linear in elevation;
// `radius_poly` describes any other (real) mirror.
struct CatadioptricModel {
  double cx_px = 0.0;  // ring centre in the image (x right, y down)
  double cy_px = 0.0;
  double r_inner_px = 0.0;             // inner edge of the usable ring (camera reflection)
  double r_outer_px = 0.0;             // outer rim of the mirror
  double elevation_inner_deg = -60.0;  // elevation seen at r_inner_px
  double elevation_outer_deg = 30.0;   // elevation seen at r_outer_px
  // r(eps) = sum_k radius_poly[k] * eps_deg^k (pixels). When non-empty it
  // replaces the linear law; the ring [r_inner_px, r_outer_px] still bounds
  // the usable image.
  std::vector<double> radius_poly;
  // Image direction of straight ahead, degrees counter-clockwise from +x as
  // the image is displayed (y down): 90 = up in the image.
  double forward_angle_deg = 90.0;
  // false: azimuth-to-the-left runs counter-clockwise in the displayed image;
  // true: clockwise, as a camera looking up into a mirror above it sees it.
  bool flip = true;

  friend bool operator==(const CatadioptricModel&, const CatadioptricModel&) = default;
};

// A 360-degree camera delivering equirectangular frames.
struct EquirectModel {
  // Fraction of the input width (from the left edge, pixel edges: 0 = left
  // edge of column 0, 1 = right edge of the last column) that is straight ahead.
  double forward_column_frac = 0.5;
  // true: ordinary equirectangular images, left-to-right = turning right.
  bool azimuth_increases_right = true;
  // Elevations at the top edge of row 0 and the bottom edge of the last row.
  double elevation_top_deg = 90.0;
  double elevation_bottom_deg = -90.0;

  friend bool operator==(const EquirectModel&, const EquirectModel&) = default;
};

using CameraModel = std::variant<CatadioptricModel, EquirectModel>;

// Radius (pixels) at which a catadioptric model images elevation_deg.
double radiusAtElevation(const CatadioptricModel& model, double elevation_deg);

// Image point (pixel centres at integer coordinates) of a direction. For the
// catadioptric model the point may lie outside the ring or the image; the
// caller decides what that means (see Unwarper).
cv::Point2d projectToImage(const CatadioptricModel& model, double azimuth_deg, double elevation_deg);
// Equirectangular: x is not wrapped into [0, width) here.
cv::Point2d projectToImage(const EquirectModel& model, cv::Size image_size, double azimuth_deg,
                           double elevation_deg);

// Errors name the offending field: non-finite values, r_outer <= r_inner,
// negative r_inner, equal inner/outer elevations, a radius_poly that is not
// strictly monotonic or goes negative between the two elevations.
Expected<void> validate(const CatadioptricModel& model);
// Errors: forward_column_frac outside [0, 1], elevations outside [-90, 90] or
// top <= bottom.
Expected<void> validate(const EquirectModel& model);
// The model's own checks, plus: a usable image size, and for a mirror its
// centre inside the image.
Expected<void> validate(const CameraModel& model, cv::Size image_size);

}  // namespace vigil::dsp
