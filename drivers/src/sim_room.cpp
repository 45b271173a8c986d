#include "vigil/drivers/sim_room.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <opencv2/imgproc.hpp>

namespace vigil::drivers::sim {

namespace {

constexpr double kPxPerM = 100.0;

// Indoor-looking procedural texture: a base colour, blurred noise at two
// scales (plaster, grain) and a few darker rectangles (doors, posters,
// shelves), so that the azimuth correlation has structure at several scales.
cv::Mat proceduralTexture(cv::Size size, cv::Scalar base, int patches, cv::RNG& rng) {
  cv::Mat coarse(size.height / 16 + 1, size.width / 16 + 1, CV_32FC3);
  rng.fill(coarse, cv::RNG::NORMAL, 0.0, 40.0);
  cv::resize(coarse, coarse, size, 0, 0, cv::INTER_CUBIC);
  cv::Mat fine(size, CV_32FC3);
  rng.fill(fine, cv::RNG::NORMAL, 0.0, 18.0);
  cv::GaussianBlur(fine, fine, cv::Size(0, 0), 1.5);
  cv::Mat tex(size, CV_32FC3, base);
  tex += coarse + fine;
  for (int i = 0; i < patches; ++i) {
    const int w = rng.uniform(20, 160);
    const int h = rng.uniform(30, std::max(31, size.height * 3 / 4));
    const int x = rng.uniform(0, std::max(1, size.width - w));
    const int y = rng.uniform(0, std::max(1, size.height - h));
    const cv::Scalar colour(rng.uniform(30.0, 220.0), rng.uniform(30.0, 220.0), rng.uniform(30.0, 220.0));
    cv::rectangle(tex, cv::Rect(x, y, w, h), colour, cv::FILLED);
  }
  cv::Mat out;
  tex.convertTo(out, CV_8UC3);
  return out;
}

}  // namespace

BoxRoom::BoxRoom(const BoxRoomParams& params) : params_(params) {
  cv::RNG rng(params.seed);
  const double perimeter = 2.0 * (params.size_x_m + params.size_y_m);
  wall_texture_ = proceduralTexture(
      cv::Size(static_cast<int>(perimeter * kPxPerM), static_cast<int>(params.height_m * kPxPerM)),
      cv::Scalar(150, 160, 170), static_cast<int>(perimeter * 1.5), rng);
  floor_texture_ = proceduralTexture(cv::Size(400, 400), cv::Scalar(90, 100, 110), 6, rng);
  ceiling_texture_ = proceduralTexture(cv::Size(400, 400), cv::Scalar(200, 200, 200), 3, rng);
}

void BoxRoom::setCamera(const dsp::CatadioptricModel& model, cv::Size image_size) {
  image_size_ = image_size;
  azimuth_rad_.create(image_size, CV_64FC1);
  tan_elevation_.create(image_size, CV_64FC1);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int y = 0; y < image_size.height; ++y) {
    for (int x = 0; x < image_size.width; ++x) {
      const double dx = x - model.cx_px;
      const double dy = model.cy_px - y;  // up in the image
      const double r = std::hypot(dx, dy);
      if (r < model.r_inner_px || r > model.r_outer_px) {
        azimuth_rad_.at<double>(y, x) = nan;
        continue;
      }
      // Inverse of dsp::projectToImage: image angle a = forward +- azimuth.
      const double a_deg = std::atan2(dy, dx) * 180.0 / std::numbers::pi;
      const double az_deg = model.flip ? model.forward_angle_deg - a_deg : a_deg - model.forward_angle_deg;
      // Elevation by inverting the radius law by bisection: the radius grows
      // monotonically from the inner to the outer elevation (validate()).
      double lo = model.elevation_inner_deg;
      double hi = model.elevation_outer_deg;
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (lo + hi);
        (dsp::radiusAtElevation(model, mid) < r ? lo : hi) = mid;
      }
      const double el_deg = 0.5 * (lo + hi);
      azimuth_rad_.at<double>(y, x) = az_deg * std::numbers::pi / 180.0;
      tan_elevation_.at<double>(y, x) = std::tan(el_deg * std::numbers::pi / 180.0);
    }
  }
}

cv::Vec3b BoxRoom::sample(double x_m, double y_m, double dir_x, double dir_y, double tan_elevation) const {
  const double sx = params_.size_x_m;
  const double sy = params_.size_y_m;
  // Distance along the horizontal direction to the nearest wall.
  double t = std::numeric_limits<double>::infinity();
  int wall = 0;
  if (dir_x > 1e-12 && (sx - x_m) / dir_x < t) { t = (sx - x_m) / dir_x; wall = 1; }
  if (dir_x < -1e-12 && -x_m / dir_x < t) { t = -x_m / dir_x; wall = 3; }
  if (dir_y > 1e-12 && (sy - y_m) / dir_y < t) { t = (sy - y_m) / dir_y; wall = 2; }
  if (dir_y < -1e-12 && -y_m / dir_y < t) { t = -y_m / dir_y; wall = 0; }
  const double z = params_.camera_height_m + t * tan_elevation;
  auto tiled = [](const cv::Mat& tex, double u_m, double v_m) {
    const int u = ((static_cast<int>(std::floor(u_m * kPxPerM)) % tex.cols) + tex.cols) % tex.cols;
    const int v = ((static_cast<int>(std::floor(v_m * kPxPerM)) % tex.rows) + tex.rows) % tex.rows;
    return tex.at<cv::Vec3b>(v, u);
  };
  if (z < 0.0) {
    const double tf = params_.camera_height_m / -tan_elevation;
    return tiled(floor_texture_, x_m + tf * dir_x, y_m + tf * dir_y);
  }
  if (z > params_.height_m) {
    const double tc = (params_.height_m - params_.camera_height_m) / tan_elevation;
    return tiled(ceiling_texture_, x_m + tc * dir_x, y_m + tc * dir_y);
  }
  // Position along the perimeter, walls in counter-clockwise order from y = 0.
  const double hx = x_m + t * dir_x;
  const double hy = y_m + t * dir_y;
  double s = 0.0;
  switch (wall) {
    case 0: s = hx; break;
    case 1: s = sx + hy; break;
    case 2: s = sx + sy + (sx - hx); break;
    default: s = 2.0 * sx + sy + (sy - hy); break;
  }
  const int u = std::clamp(static_cast<int>(s * kPxPerM), 0, wall_texture_.cols - 1);
  const int v = std::clamp(static_cast<int>((params_.height_m - z) * kPxPerM), 0, wall_texture_.rows - 1);
  return wall_texture_.at<cv::Vec3b>(v, u);
}

void BoxRoom::render(const Pose2D& pose, cv::Mat& image) const {
  CV_Assert(!azimuth_rad_.empty());
  image.create(image_size_, CV_8UC3);
  const cv::Vec3b background(215, 215, 210);
  for (int y = 0; y < image_size_.height; ++y) {
    const double* az = azimuth_rad_.ptr<double>(y);
    const double* te = tan_elevation_.ptr<double>(y);
    auto* out = image.ptr<cv::Vec3b>(y);
    for (int x = 0; x < image_size_.width; ++x) {
      if (std::isnan(az[x])) {
        out[x] = background;
        continue;
      }
      const double world = pose.heading_rad + az[x];
      out[x] = sample(pose.x_m, pose.y_m, std::cos(world), std::sin(world), te[x]);
    }
  }
}

}  // namespace vigil::drivers::sim
