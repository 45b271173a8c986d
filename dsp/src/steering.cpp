#include "vigil/dsp/steering.hpp"

#include <algorithm>
#include <cmath>

namespace vigil::dsp {

SteeringCommand steeringLaw(const SteeringParams& params, double theta_delta_rad, double linear_mps,
                            double teach_turn_rate_radpm) {
  SteeringCommand c;
  c.linear_mps = linear_mps;
  // Eq. 4: theta_delta > 0 means the robot is turned left of the reference
  // (counter-clockwise), so it must turn right (omega < 0). A flipped sign is
  // positive feedback and leaves the route (docs/algorithms.md §5).
  double omega = -params.gain_per_s * theta_delta_rad;
  if (params.feed_forward) omega += linear_mps * teach_turn_rate_radpm;
  if (!std::isfinite(omega)) omega = 0.0;
  const double limit = std::abs(params.max_turn_rate_radps);
  c.saturated = std::abs(omega) > limit;
  c.angular_radps = std::clamp(omega, -limit, limit);
  return c;
}

SteeringCommand SteeringController::compute(const RouteGeometry& route, double distance_m,
                                            double theta_delta_rad) const {
  const bool tight =
      route.isTightTurnAhead(distance_m, params_.tight_turn_lookahead_m, params_.tight_turn_threshold_deg);
  const double v = tight ? params_.turn_speed_mps : params_.straight_speed_mps;
  SteeringCommand c = steeringLaw(params_, theta_delta_rad, v, route.turnRateAt(distance_m));
  c.tight_turn = tight;
  return c;
}

}  // namespace vigil::dsp
