#include "vigil/drivers/sim/scripted_gamepad.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <utility>

namespace vigil::drivers::sim {

namespace {
constexpr const char* kDevice = "scripted gamepad";
bool positive(double v) {
  return std::isfinite(v) && v > 0.0;
}
double wrapPi(double a) {
  return std::remainder(a, 2.0 * std::numbers::pi);
}
}  // namespace

ScriptedGamepad::ScriptedGamepad(std::vector<Pose2D> route, const TeleopMapping& mapping,
                                 const ScriptedGamepadParams& params)
    : route_(std::move(route)), mapping_(mapping), params_(params) {
  cumulative_m_.reserve(route_.size());
  turn_rad_.reserve(route_.size());
}

Expected<void> ScriptedGamepad::configure() {
  if (auto ok = lifecycle_.checkConfigure(kDevice); !ok) return ok;
  const auto bad = [](const std::string& what) { return makeError(std::string(kDevice) + ": " + what); };
  if (auto ok = mapping_.validate(); !ok) return bad(ok.error().message);
  if (route_.size() < 2) return bad("a route needs at least two waypoints");
  const ScriptedGamepadParams& p = params_;
  if (!positive(p.straight_mps) || !positive(p.turn_mps)) return bad("speeds must be > 0");
  if (!positive(p.min_turn_radius_m)) return bad("min_turn_radius_m must be > 0");
  if (!positive(p.lookahead_m)) return bad("lookahead_m must be > 0");
  if (!positive(p.goal_tolerance_m)) return bad("goal_tolerance_m must be > 0");
  if (!(p.corner_rad >= 0.0) || !(p.corner_zone_m >= 0.0))
    return bad("corner_rad and corner_zone_m must be >= 0");
  if (p.turbo && mapping_.enable_turbo_button < 0)
    return bad("turbo asked for but the mapping has no turbo button");

  cumulative_m_.assign(route_.size(), 0.0);
  turn_rad_.assign(route_.size(), 0.0);
  for (std::size_t i = 1; i < route_.size(); ++i) {
    const double len = std::hypot(route_[i].x_m - route_[i - 1].x_m, route_[i].y_m - route_[i - 1].y_m);
    if (!(len > 1e-6)) return bad("waypoint " + std::to_string(i) + " repeats the one before it");
    cumulative_m_[i] = cumulative_m_[i - 1] + len;
  }
  for (std::size_t i = 1; i + 1 < route_.size(); ++i) {
    const double in = std::atan2(route_[i].y_m - route_[i - 1].y_m, route_[i].x_m - route_[i - 1].x_m);
    const double out = std::atan2(route_[i + 1].y_m - route_[i].y_m, route_[i + 1].x_m - route_[i].x_m);
    turn_rad_[i] = wrapPi(out - in);
  }
  segment_ = 0;
  progress_m_ = 0.0;
  finished_ = false;
  unplugged_ = false;
  have_state_ = false;
  state_ = JoystickState{};
  lifecycle_.commit(LifecycleState::kInactive);
  return {};
}

Expected<void> ScriptedGamepad::activate() {
  if (auto ok = lifecycle_.checkActivate(kDevice); !ok) return ok;
  lifecycle_.commit(LifecycleState::kActive);
  return {};
}

Expected<void> ScriptedGamepad::deactivate() {
  if (auto ok = lifecycle_.checkDeactivate(kDevice); !ok) return ok;
  have_state_ = false;
  lifecycle_.commit(LifecycleState::kInactive);
  return {};
}

bool ScriptedGamepad::latest(JoystickState& state) const {
  if (!lifecycle_.active() || !have_state_) return false;
  state = state_;
  return true;
}

ScriptedGamepad::Point ScriptedGamepad::pointAt(double s_m) const {
  std::size_t j = segment_;
  while (j + 2 < route_.size() && cumulative_m_[j + 1] < s_m) ++j;
  const double len = cumulative_m_[j + 1] - cumulative_m_[j];
  const double t = std::clamp((s_m - cumulative_m_[j]) / len, 0.0, 1.0);
  return {route_[j].x_m + t * (route_[j + 1].x_m - route_[j].x_m),
          route_[j].y_m + t * (route_[j + 1].y_m - route_[j].y_m)};
}

bool ScriptedGamepad::nearCorner(double s_m) const {
  for (std::size_t i = 1; i + 1 < route_.size(); ++i) {
    if (std::abs(turn_rad_[i]) > params_.corner_rad &&
        std::abs(cumulative_m_[i] - s_m) <= params_.corner_zone_m)
      return true;
  }
  return false;
}

// Closest point on the route, searched forward from the current segment and
// at most a few look-aheads ahead, so that a route passing near itself (a
// loop) does not make the operator jump ahead; progress never goes back.
void ScriptedGamepad::track(const Pose2D& pose) {
  const double window_m = progress_m_ + 4.0 * params_.lookahead_m;
  double best_d2 = std::numeric_limits<double>::infinity();
  double best_s = progress_m_;
  std::size_t best_j = segment_;
  for (std::size_t j = segment_; j + 1 < route_.size() && cumulative_m_[j] <= window_m; ++j) {
    const double ax = route_[j].x_m, ay = route_[j].y_m;
    const double dx = route_[j + 1].x_m - ax, dy = route_[j + 1].y_m - ay;
    const double len2 = dx * dx + dy * dy;
    const double t = std::clamp(((pose.x_m - ax) * dx + (pose.y_m - ay) * dy) / len2, 0.0, 1.0);
    const double ex = ax + t * dx - pose.x_m, ey = ay + t * dy - pose.y_m;
    const double d2 = ex * ex + ey * ey;
    if (d2 < best_d2) {
      best_d2 = d2;
      best_s = cumulative_m_[j] + t * std::sqrt(len2);
      best_j = j;
    }
  }
  if (best_s >= progress_m_) {
    progress_m_ = best_s;
    segment_ = best_j;
  }
}

void ScriptedGamepad::update(const Pose2D& true_pose, std::int64_t now_ns) {
  if (!lifecycle_.active()) return;
  state_.stamp_ns = now_ns;
  have_state_ = true;
  if (unplugged_ || now_ns >= params_.unplug_at_ns) {
    unplugged_ = true;  // stays unplugged; the last stick position stays as it was
    state_.connected = false;
    return;
  }
  state_.connected = true;

  const double total_m = cumulative_m_.back();
  if (!finished_) {
    track(true_pose);
    const Pose2D& end = route_.back();
    const double to_end_m = std::hypot(end.x_m - true_pose.x_m, end.y_m - true_pose.y_m);
    if (to_end_m <= params_.goal_tolerance_m || progress_m_ >= total_m - 1e-9) finished_ = true;
  }
  if (finished_) {  // sticks centred, deadman let go
    state_.axes[static_cast<std::size_t>(mapping_.axis_linear)] = 0.0F;
    state_.axes[static_cast<std::size_t>(mapping_.axis_angular)] = 0.0F;
    state_.buttons = 0;
    return;
  }

  // Pure pursuit: the arc through the look-ahead point, kappa = 2 y / d^2
  // in the robot frame; a point behind means turn as tight as allowed.
  const Point target = pointAt(std::min(progress_m_ + params_.lookahead_m, total_m));
  const double dx = target.x - true_pose.x_m, dy = target.y - true_pose.y_m;
  const double c = std::cos(true_pose.heading_rad), s = std::sin(true_pose.heading_rad);
  const double ahead = c * dx + s * dy;
  const double left = -s * dx + c * dy;
  const double max_kappa = 1.0 / params_.min_turn_radius_m;
  const double d2 = ahead * ahead + left * left;
  double kappa = 0.0;
  if (ahead <= 0.0)
    kappa = std::copysign(max_kappa, left);
  else if (d2 > 0.0)
    kappa = std::clamp(2.0 * left / d2, -max_kappa, max_kappa);

  const bool turning = nearCorner(progress_m_) || total_m - progress_m_ < params_.corner_zone_m ||
                       std::abs(kappa) > 0.5 * max_kappa;
  double v = turning ? params_.turn_mps : params_.straight_mps;
  // Full stick is the most the pad can say; slowing down keeps the curve.
  const bool turbo = params_.turbo;
  v = std::min(v, turbo ? mapping_.scale_linear_turbo : mapping_.scale_linear);
  mapping_.express(v, v * kappa, turbo, state_);
  if (now_ns >= params_.release_deadman_at_ns) {
    state_.buttons &= ~(1U << static_cast<unsigned>(mapping_.enable_button));
    if (mapping_.enable_turbo_button >= 0)
      state_.buttons &= ~(1U << static_cast<unsigned>(mapping_.enable_turbo_button));
  }
}

}  // namespace vigil::drivers::sim
