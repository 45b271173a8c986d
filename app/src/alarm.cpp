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

double footRange(double foot_elevation_deg, const AlarmParams& params) {
  constexpr double kPi = 3.14159265358979323846;
  const double below = -foot_elevation_deg * kPi / 180.0;
  if (below <= 0.0) return params.max_range_m;
  return std::min(params.camera_height_m / std::tan(below), params.max_range_m);
}

float footRow(const cv::Mat& mask, const dsp::TrackEstimate& estimate, int window) {
  CV_Assert(mask.type() == CV_8UC1 && !mask.empty());
  const int w = mask.cols;
  const int half = window / 2;
  const int x0 = static_cast<int>(std::lround(estimate.x_px)) - half;
  auto rowHas = [&](int row) {
    const std::uint8_t* p = mask.ptr<std::uint8_t>(row);
    for (int i = 0; i < window; ++i)
      if (p[((x0 + i) % w + w) % w] != 0) return true;
    return false;
  };
  // Down from the estimate while the blob goes on (gaps of up to 2 rows: the
  // opening leaves holes in a foot), the lowest row found is the foot.
  constexpr int kMaxGapRows = 2;
  int foot = -1;
  int gap = 0;
  for (int row = std::clamp(static_cast<int>(estimate.y_px), 0, mask.rows - 1); row < mask.rows; ++row) {
    if (rowHas(row)) {
      foot = row;
      gap = 0;
    } else if (foot >= 0 && ++gap > kMaxGapRows) {
      break;
    }
  }
  return foot < 0 ? estimate.y_px : static_cast<float>(foot) + 0.5f;
}

void AlarmLogic::newPass() {
  count_ = 0;
  oldest_ = 0;
  following_.reset();
  candidate_.active = false;
  pass_start_m_.reset();
}

AlarmLogic::Remembered AlarmLogic::sighting(const TrackObservation& obs, double azimuth_deg) {
  Remembered r;
  r.route_m = obs.route_distance_m;
  r.azimuth_deg = azimuth_deg;
  r.stamp_ns = obs.stamp_ns;
  r.has_position = obs.has_position;
  r.x_m = obs.x_m;
  r.y_m = obs.y_m;
  r.range_m = obs.range_m;
  return r;
}

std::optional<std::size_t> AlarmLogic::findNearByBearing(double route_m, double azimuth_deg,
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

std::optional<std::size_t> AlarmLogic::findNear(const Remembered& seen, bool moving) const {
  if (!seen.has_position) return findNearByBearing(seen.route_m, seen.azimuth_deg, seen.stamp_ns);
  // A walker that has just stopped is still the walker for a moment.
  constexpr double kWalkerStopsS = 2.0;
  std::optional<std::size_t> best;
  double best_slack = 0.0;
  for (std::size_t i = 0; i < count_; ++i) {
    const Remembered& o = objects_[i];
    if (!o.has_position) continue;
    const double gap_s = std::max(0.0, static_cast<double>(seen.stamp_ns - o.stamp_ns) / 1e9);
    double allowed = params_.same_place_m + params_.range_error_fraction * std::max(seen.range_m, o.range_m);
    if (o.moving && (moving || gap_s <= kWalkerStopsS)) {
      allowed += params_.walking_speed_mps * gap_s;
    } else if (o.moving != moving) {
      continue;  // a walker is not the suitcase it walks past, nor the other way round
    }
    const double slack = allowed - std::hypot(seen.x_m - o.x_m, seen.y_m - o.y_m);
    if (slack >= 0.0 && (!best || slack > best_slack)) {
      best_slack = slack;
      best = i;
    }
  }
  return best;
}

AlarmEvent AlarmLogic::remember(const Remembered& seen, bool moving, const TrackObservation& obs) {
  // A new object: remember it (overwriting the oldest when full) and alarm.
  std::size_t slot = count_;
  if (count_ < kMaxObjects) {
    ++count_;
  } else {
    slot = oldest_;
    oldest_ = (oldest_ + 1) % kMaxObjects;
  }
  objects_[slot] = seen;
  objects_[slot].moving = moving;
  following_ = slot;
  AlarmEvent e;
  e.id = next_id_++;
  e.stamp_ns = obs.stamp_ns;
  e.frame_sequence = obs.frame_sequence;
  e.route_distance_m = obs.route_distance_m;
  e.azimuth_deg = seen.azimuth_deg;
  e.elevation_deg = panorama_.elevationDeg(obs.estimate.y_px);
  e.x_px = obs.estimate.x_px;
  e.y_px = obs.estimate.y_px;
  e.weight_share = obs.estimate.weight_share;
  e.anomaly_pixels = obs.estimate.anomaly_pixels;
  e.method = method_;
  return e;
}

std::optional<AlarmEvent> AlarmLogic::update(const TrackObservation& obs) {
  if (!pass_start_m_) pass_start_m_ = obs.route_distance_m;
  if (!obs.confirmed || obs.route_distance_m - *pass_start_m_ < params_.settle_m) {
    following_.reset();
    candidate_.active = false;
    return std::nullopt;
  }
  if (!obs.passing) return std::nullopt;
  const double azimuth = panorama_.azimuthDeg(obs.estimate.x_px);
  const Remembered seen = sighting(obs, azimuth);
  if (following_) {
    Remembered& o = objects_[*following_];
    if (std::abs(azimuthDifferenceDeg(azimuth, o.azimuth_deg)) <= params_.max_step_deg) {
      const bool moving = o.moving;
      o = seen;  // the same object, followed
      o.moving = moving;
      return std::nullopt;
    }
    following_.reset();  // the filter jumped to another blob: judge it afresh
  }
  if (candidate_.active &&
      std::abs(azimuthDifferenceDeg(azimuth, candidate_.last.azimuth_deg)) > params_.max_step_deg)
    candidate_.active = false;
  if (!candidate_.active) {
    candidate_.active = true;
    candidate_.first_ns = obs.stamp_ns;
    candidate_.first_x_m = seen.x_m;
    candidate_.first_y_m = seen.y_m;
  }
  candidate_.last = seen;
  const double followed_s = static_cast<double>(obs.stamp_ns - candidate_.first_ns) / 1e9;
  if (followed_s < params_.alarm_after_s) return std::nullopt;
  const double speed_mps =
      seen.has_position && followed_s > 0.0
          ? std::hypot(seen.x_m - candidate_.first_x_m, seen.y_m - candidate_.first_y_m) / followed_s
          : 0.0;
  const bool moving = speed_mps > params_.moving_speed_mps;
  if (speed_mps > params_.implausible_speed_mps) {
    candidate_.first_ns = obs.stamp_ns;  // not one object yet: follow it afresh
    candidate_.first_x_m = seen.x_m;
    candidate_.first_y_m = seen.y_m;
    return std::nullopt;
  }
  candidate_.active = false;
  if (auto near = findNear(seen, moving)) {
    following_ = near;
    Remembered& o = objects_[*near];
    const bool was_moving = o.moving;
    o = seen;
    o.moving = was_moving || moving;
    return std::nullopt;
  }
  return remember(seen, moving, obs);
}

}  // namespace vigil::app
