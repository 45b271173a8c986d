#include "vigil/dsp/route_model.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

namespace vigil::dsp {

namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
// Tolerance on the selection limits, so that a step landing exactly on a limit
// (e.g. 5 steps of 7 cm against 35 cm) counts as within it.
constexpr double kLimitEps = 1e-9;

}  // namespace

double wrapToPi(double angle_rad) {
  double a = std::remainder(angle_rad, 2.0 * std::numbers::pi);  // [-pi, pi]
  if (a <= -std::numbers::pi) a += 2.0 * std::numbers::pi;
  return a;
}

// ---------------------------------------------------------------- selector

ReferenceSelector::ReferenceSelector(ReferenceSelectorParams params) : params_(params) {
  reset();
}

void ReferenceSelector::reset() {
  started_ = false;
  previous_pose_ = {};
  distance_m_ = 0.0;
  unwrapped_heading_rad_ = 0.0;
  last_step_m_ = 0.0;
  last_step_rad_ = 0.0;
  references_taken_ = 0;
  last_reference_ = {};
  last_reference_unwrapped_heading_rad_ = 0.0;
  next_fixed_target_m_ = 0.0;
}

bool ReferenceSelector::update(const OdometryPose& pose, ReferencePose* taken) {
  bool take = false;
  if (!started_) {
    started_ = true;
    distance_m_ = 0.0;
    unwrapped_heading_rad_ = pose.heading_rad;
    next_fixed_target_m_ = params_.fixed_spacing_m;
    take = true;
  } else {
    last_step_m_ = std::hypot(pose.x_m - previous_pose_.x_m, pose.y_m - previous_pose_.y_m);
    last_step_rad_ = wrapToPi(pose.heading_rad - previous_pose_.heading_rad);
    distance_m_ += last_step_m_;
    unwrapped_heading_rad_ += last_step_rad_;

    const double since_m = distance_m_ - last_reference_.distance_m;
    const double since_rad = std::abs(unwrapped_heading_rad_ - last_reference_unwrapped_heading_rad_);
    // The selector cannot go back to the previous frame, so it predicts the
    // next step from this one: take the current frame if one more such step
    // would leave either limit of paper §3.4. That keeps consecutive
    // references within both limits while the motion is smooth.
    const bool rotation_limit =
        since_rad + std::abs(last_step_rad_) > params_.max_rotation_deg * kDegToRad + kLimitEps;
    if (params_.policy == ReferencePolicy::kMaxSeparation) {
      take = rotation_limit || since_m + last_step_m_ > params_.max_spacing_m + kLimitEps;
    } else {
      // Fixed spacing on a grid of distances (not relative to the last
      // reference) so that the mean spacing is exactly fixed_spacing_m: take
      // the frame nearest to each grid point.
      const bool grid = distance_m_ + 0.5 * last_step_m_ >= next_fixed_target_m_ - kLimitEps;
      if (grid) {
        while (next_fixed_target_m_ <= distance_m_ + 0.5 * last_step_m_ + kLimitEps) {
          next_fixed_target_m_ += params_.fixed_spacing_m;
        }
      }
      take = grid || rotation_limit;
    }
  }
  previous_pose_ = pose;
  if (take) {
    last_reference_ = ReferencePose{distance_m_, pose.x_m, pose.y_m, pose.heading_rad};
    last_reference_unwrapped_heading_rad_ = unwrapped_heading_rad_;
    ++references_taken_;
    if (taken != nullptr) *taken = last_reference_;
  }
  return take;
}

// ---------------------------------------------------------------- geometry

Expected<RouteGeometry> RouteGeometry::create(std::span<const ReferencePose> references,
                                              double turn_rate_half_window_m) {
  if (references.empty()) return makeError("route has no references");
  if (!(turn_rate_half_window_m > 0.0) || !std::isfinite(turn_rate_half_window_m)) {
    return makeError("turn-rate half window must be positive, got " +
                     std::to_string(turn_rate_half_window_m));
  }
  for (std::size_t i = 0; i < references.size(); ++i) {
    const ReferencePose& r = references[i];
    if (!std::isfinite(r.distance_m) || !std::isfinite(r.heading_rad) || !std::isfinite(r.x_m) ||
        !std::isfinite(r.y_m)) {
      return makeError("reference " + std::to_string(i) + " has a non-finite pose");
    }
    if (i > 0 && r.distance_m < references[i - 1].distance_m) {
      return makeError("reference " + std::to_string(i) + " distance " + std::to_string(r.distance_m) +
                       " m is before the previous reference's " +
                       std::to_string(references[i - 1].distance_m) + " m");
    }
  }
  RouteGeometry g;
  g.turn_rate_half_window_m_ = turn_rate_half_window_m;
  g.distances_m_.reserve(references.size());
  g.headings_rad_.reserve(references.size());
  double heading = references.front().heading_rad;
  for (std::size_t i = 0; i < references.size(); ++i) {
    // Unwrap: the heading change between neighbouring references is small
    // (<= 5 deg by paper §3.4's selection), so the wrapped difference is the
    // true one.
    if (i > 0) heading += wrapToPi(references[i].heading_rad - references[i - 1].heading_rad);
    g.distances_m_.push_back(references[i].distance_m);
    g.headings_rad_.push_back(heading);
  }
  return g;
}

RouteGeometry::RouteGeometry(std::span<const ReferencePose> references, double turn_rate_half_window_m) {
  Expected<RouteGeometry> g = create(references, turn_rate_half_window_m);
  if (!g) throw std::invalid_argument(g.error().message);
  *this = std::move(g.value());
}

RouteBracket RouteGeometry::bracket(double distance_m) const {
  const int n = referenceCount();
  if (n == 0) return {};
  const auto it = std::upper_bound(distances_m_.begin(), distances_m_.end(), distance_m);
  const int upper = static_cast<int>(it - distances_m_.begin());
  if (upper == 0) return {0, 0, 0.0};
  if (upper == n) return {n - 1, n - 1, 0.0};
  const double d0 = distances_m_[static_cast<std::size_t>(upper - 1)];
  const double d1 = distances_m_[static_cast<std::size_t>(upper)];
  return {upper - 1, upper, (distance_m - d0) / (d1 - d0)};  // d1 > d0: upper_bound is strict
}

int RouteGeometry::nearestReference(double distance_m) const {
  const RouteBracket b = bracket(distance_m);
  return b.fraction <= 0.5 ? b.behind : b.front;
}

double RouteGeometry::headingAt(double distance_m) const {
  if (empty()) return 0.0;
  const RouteBracket b = bracket(distance_m);
  const double h0 = headings_rad_[static_cast<std::size_t>(b.behind)];
  const double h1 = headings_rad_[static_cast<std::size_t>(b.front)];
  return h0 + b.fraction * (h1 - h0);
}

double RouteGeometry::turnRateAt(double distance_m) const {
  if (empty()) return 0.0;
  const double a = std::clamp(distance_m - turn_rate_half_window_m_, start_m(), end_m());
  const double b = std::clamp(distance_m + turn_rate_half_window_m_, start_m(), end_m());
  // Less than a tenth of the window left at a route end: no rate to speak of.
  if (b - a < 0.1 * turn_rate_half_window_m_) return 0.0;
  return (headingAt(b) - headingAt(a)) / (b - a);
}

bool RouteGeometry::isTightTurnAhead(double distance_m, double lookahead_m, double threshold_deg) const {
  if (empty()) return false;
  const double end = distance_m + lookahead_m;
  double lo = headingAt(distance_m);
  double hi = lo;
  const double h_end = headingAt(end);
  lo = std::min(lo, h_end);
  hi = std::max(hi, h_end);
  // The interpolated heading is piecewise linear: its extremes over the
  // window are at the ends or at reference nodes inside it (all of a group
  // of references sharing one distance, where the teacher turned on the spot).
  const auto first = std::lower_bound(distances_m_.begin(), distances_m_.end(), distance_m);
  for (auto it = first; it != distances_m_.end() && *it <= end; ++it) {
    const double h = headings_rad_[static_cast<std::size_t>(it - distances_m_.begin())];
    lo = std::min(lo, h);
    hi = std::max(hi, h);
  }
  return hi - lo > threshold_deg * kDegToRad;
}

}  // namespace vigil::dsp
