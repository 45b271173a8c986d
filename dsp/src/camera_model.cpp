// Camera models (docs/algorithms.md §1.2).
#include "vigil/dsp/camera_model.hpp"

#include <cmath>
#include <cstdio>
#include <string>

namespace vigil::dsp {
namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

double evalPoly(const std::vector<double>& c, double x) {
  double acc = 0.0;
  for (auto it = c.rbegin(); it != c.rend(); ++it) acc = acc * x + *it;  // Horner
  return acc;
}

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

}  // namespace

double radiusAtElevation(const CatadioptricModel& model, double elevation_deg) {
  if (!model.radius_poly.empty()) return evalPoly(model.radius_poly, elevation_deg);
  // Equiangular mirror (Chahl & Srinivasan 2000, the paper's §2 mirror):
  // radius proportional to elevation, pinned at the two ring edges.
  const double t =
      (elevation_deg - model.elevation_inner_deg) / (model.elevation_outer_deg - model.elevation_inner_deg);
  return model.r_inner_px + t * (model.r_outer_px - model.r_inner_px);
}

cv::Point2d projectToImage(const CatadioptricModel& model, double azimuth_deg, double elevation_deg) {
  const double r = radiusAtElevation(model, elevation_deg);
  // Image angle counter-clockwise as displayed; a flipped mirror image runs
  // the robot's left clockwise.
  const double angle_deg = model.forward_angle_deg + (model.flip ? -azimuth_deg : azimuth_deg);
  const double a = angle_deg * kDegToRad;
  // y grows downwards, so counter-clockwise on screen is -sin.
  return {model.cx_px + r * std::cos(a), model.cy_px - r * std::sin(a)};
}

cv::Point2d projectToImage(const EquirectModel& model, cv::Size image_size, double azimuth_deg,
                           double elevation_deg) {
  const double w = image_size.width;
  const double h = image_size.height;
  // Pixel-edge coordinate of the direction, then -0.5 for pixel centres.
  const double sign = model.azimuth_increases_right ? -1.0 : 1.0;  // azimuth is to the LEFT
  const double x_edge = model.forward_column_frac * w + sign * azimuth_deg / 360.0 * w;
  const double y_edge =
      (model.elevation_top_deg - elevation_deg) / (model.elevation_top_deg - model.elevation_bottom_deg) * h;
  return {x_edge - 0.5, y_edge - 0.5};
}

Expected<void> validate(const CatadioptricModel& m) {
  const double fields[] = {m.cx_px,
                           m.cy_px,
                           m.r_inner_px,
                           m.r_outer_px,
                           m.elevation_inner_deg,
                           m.elevation_outer_deg,
                           m.forward_angle_deg};
  for (double v : fields)
    if (!std::isfinite(v)) return makeError("catadioptric model: non-finite value");
  if (m.r_inner_px < 0.0)
    return makeError("catadioptric model: r_inner must be >= 0 (got " + num(m.r_inner_px) + ")");
  if (m.r_outer_px <= m.r_inner_px)
    return makeError("catadioptric model: r_outer (" + num(m.r_outer_px) + ") must exceed r_inner (" +
                     num(m.r_inner_px) + ")");
  if (std::abs(m.elevation_outer_deg - m.elevation_inner_deg) < 1e-6)
    return makeError("catadioptric model: elevation_inner_deg and elevation_outer_deg must differ");
  if (std::abs(m.elevation_inner_deg) > 90.0 || std::abs(m.elevation_outer_deg) > 90.0)
    return makeError("catadioptric model: elevations must lie in [-90, 90] deg");
  if (!m.radius_poly.empty()) {
    for (double c : m.radius_poly)
      if (!std::isfinite(c)) return makeError("catadioptric model: radius_poly has a non-finite coefficient");
    // A radius law must be one-to-one over the ring, or two elevations would
    // share one image circle.
    const double e0 = m.elevation_inner_deg;
    const double e1 = m.elevation_outer_deg;
    constexpr int kSteps = 200;
    double prev = radiusAtElevation(m, e0);
    double dir = 0.0;
    for (int i = 1; i <= kSteps; ++i) {
      const double r = radiusAtElevation(m, e0 + (e1 - e0) * i / kSteps);
      if (r < 0.0 || prev < 0.0)
        return makeError("catadioptric model: radius_poly is negative between the ring elevations");
      const double step = r - prev;
      if (step == 0.0 || (dir != 0.0 && (step > 0.0) != (dir > 0.0)))
        return makeError(
            "catadioptric model: radius_poly is not strictly monotonic between the ring elevations");
      dir = step;
      prev = r;
    }
  }
  return {};
}

Expected<void> validate(const EquirectModel& m) {
  if (!std::isfinite(m.forward_column_frac) || m.forward_column_frac < 0.0 || m.forward_column_frac > 1.0)
    return makeError("equirect model: forward_column_frac must lie in [0, 1] (got " +
                     num(m.forward_column_frac) + ")");
  if (!std::isfinite(m.elevation_top_deg) || !std::isfinite(m.elevation_bottom_deg) ||
      m.elevation_top_deg > 90.0 || m.elevation_bottom_deg < -90.0)
    return makeError("equirect model: elevations must lie in [-90, 90] deg");
  if (m.elevation_top_deg <= m.elevation_bottom_deg)
    return makeError("equirect model: elevation_top_deg must exceed elevation_bottom_deg");
  return {};
}

Expected<void> validate(const CameraModel& model, cv::Size image_size) {
  if (image_size.width < 8 || image_size.height < 8)
    return makeError("camera: image size " + std::to_string(image_size.width) + "x" +
                     std::to_string(image_size.height) + " is too small (at least 8x8)");
  if (const auto* cat = std::get_if<CatadioptricModel>(&model)) {
    if (auto ok = validate(*cat); !ok) return ok;
    if (cat->cx_px < 0.0 || cat->cy_px < 0.0 || cat->cx_px > image_size.width - 1 ||
        cat->cy_px > image_size.height - 1)
      return makeError("catadioptric model: centre (" + num(cat->cx_px) + ", " + num(cat->cy_px) +
                       ") lies outside the " + std::to_string(image_size.width) + "x" +
                       std::to_string(image_size.height) + " image");
    return {};
  }
  return validate(std::get<EquirectModel>(model));
}

}  // namespace vigil::dsp
