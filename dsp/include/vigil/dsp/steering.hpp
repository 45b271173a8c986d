#pragma once
// Steering law (paper §3.6, eq. 4; docs/algorithms.md §5).
//
//   omega = -kappa * theta_delta + v * d(theta_teach)/dd,   |omega| <= omega_max
//
// The feed-forward term (decided, beyond the paper) turns at the teach run's
// rate so that the proportional term only corrects the error. Speed: 0.25 m/s
// on straight sections, 0.15 m/s in tight turns (taught heading changing by
// more than 20 deg over the next 0.5 m). No allocation.
#include "vigil/dsp/route_model.hpp"

namespace vigil::dsp {

struct SteeringParams {
  double gain_per_s = 3.0;                 // kappa; 2-4 s^-1 worked in the prototype, <= 1 lags in turns
  double max_turn_rate_radps = 0.6;        // omega_max
  double straight_speed_mps = 0.25;        // paper §3.6
  double turn_speed_mps = 0.15;            // paper §3.6
  double tight_turn_lookahead_m = 0.5;     // decided
  double tight_turn_threshold_deg = 20.0;  // decided
  bool feed_forward = true;                // decided: v * d(theta_teach)/dd
};

struct SteeringCommand {
  double linear_mps = 0.0;
  double angular_radps = 0.0;
  bool tight_turn = false;
  bool saturated = false;  // |omega| was limited to max_turn_rate_radps
};

// Eq. 4 with the feed-forward, saturated. teach_turn_rate_radpm is
// d(theta_teach)/dd at the robot's position.
SteeringCommand steeringLaw(const SteeringParams& params, double theta_delta_rad, double linear_mps,
                            double teach_turn_rate_radpm);

class SteeringController {
 public:
  explicit SteeringController(SteeringParams params = {}) : params_(params) {}

  // Command at route distance distance_m (the localiser's estimate) for the
  // current theta_delta estimate.
  SteeringCommand compute(const RouteGeometry& route, double distance_m, double theta_delta_rad) const;

  const SteeringParams& params() const { return params_; }

 private:
  SteeringParams params_;
};

}  // namespace vigil::dsp
