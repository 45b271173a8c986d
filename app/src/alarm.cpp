#include "vigil/app/alarm.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace vigil::app {

std::string_view AlarmEvent::methodName() const {
  return {method.data(), ::strnlen(method.data(), method.size())};
}

double azimuthDifferenceDeg(double a_deg, double b_deg) {
  double d = std::fmod(a_deg - b_deg, 360.0);
  if (d <= -180.0) d += 360.0;
  if (d > 180.0) d -= 360.0;
  return d;
}

AlarmLogic::AlarmLogic(AlarmParams params, dsp::PanoramaSpec panorama, std::string_view method)
    : params_(params), panorama_(panorama) {
  const std::size_t n = std::min(method.size(), method_.size() - 1);
  std::memcpy(method_.data(), method.data(), n);
}

void AlarmLogic::newPass() {
  count_ = 0;
  oldest_ = 0;
  following_.reset();
}

std::optional<std::size_t> AlarmLogic::findNear(double route_m, double azimuth_deg,
                                                std::int64_t stamp_ns) const {
  std::optional<std::size_t> best;
  double best_az = params_.same_object_azimuth_deg;
  for (std::size_t i = 0; i < count_; ++i) {
    const Remembered& o = objects_[i];
    const bool near_on_route = std::abs(o.route_m - route_m) <= params_.same_object_route_m;
    const bool seen_lately = static_cast<double>(stamp_ns - o.stamp_ns) / 1e9 <= params_.same_object_gap_s;
    if (!near_on_route && !seen_lately) continue;
    const double az = std::abs(azimuthDifferenceDeg(o.azimuth_deg, azimuth_deg));
    if (az <= best_az) {
      best_az = az;
      best = i;
    }
  }
  return best;
}

std::optional<AlarmEvent> AlarmLogic::update(const TrackObservation& obs) {
  if (!obs.confirmed) {
    following_.reset();
    return std::nullopt;
  }
  if (!obs.passing) return std::nullopt;
  const double azimuth = panorama_.azimuthDeg(obs.estimate.x_px);
  if (following_) {
    Remembered& o = objects_[*following_];
    if (std::abs(azimuthDifferenceDeg(azimuth, o.azimuth_deg)) <= params_.max_step_deg) {
      o = {obs.route_distance_m, azimuth, obs.stamp_ns};  // the same object, followed
      return std::nullopt;
    }
    following_.reset();  // the filter jumped to another blob: judge it afresh
  }
  if (auto near = findNear(obs.route_distance_m, azimuth, obs.stamp_ns)) {
    following_ = near;
    objects_[*near] = {obs.route_distance_m, azimuth, obs.stamp_ns};
    return std::nullopt;
  }
  // A new object: remember it (overwriting the oldest when full) and alarm.
  std::size_t slot = count_;
  if (count_ < kMaxObjects) {
    ++count_;
  } else {
    slot = oldest_;
    oldest_ = (oldest_ + 1) % kMaxObjects;
  }
  objects_[slot] = {obs.route_distance_m, azimuth, obs.stamp_ns};
  following_ = slot;
  AlarmEvent e;
  e.id = next_id_++;
  e.stamp_ns = obs.stamp_ns;
  e.frame_sequence = obs.frame_sequence;
  e.route_distance_m = obs.route_distance_m;
  e.azimuth_deg = azimuth;
  e.elevation_deg = panorama_.elevationDeg(obs.estimate.y_px);
  e.x_px = obs.estimate.x_px;
  e.y_px = obs.estimate.y_px;
  e.weight_share = obs.estimate.weight_share;
  e.anomaly_pixels = obs.estimate.anomaly_pixels;
  e.method = method_;
  return e;
}

}  // namespace vigil::app
