#pragma once
// Relative-orientation Kalman filter (paper §3.5, eq. 3; docs/algorithms.md §4).
//
// State theta_delta = robot heading now - robot heading at the matched
// reference (rad, positive counter-clockwise), variance P. Scalar: no
// allocation anywhere.
#include <numbers>
#include <span>

#include "vigil/dsp/icc.hpp"

namespace vigil::dsp {

struct OrientationKalmanParams {
  // Process noise added per predict(): a per-step floor, a random walk in
  // distance, and a fraction of the odometry rotations (odometry heading error
  // grows with the turning done, in the teach run and now).
  double process_sigma_per_step_rad = 0.3 * std::numbers::pi / 180.0;    // 0.3 deg
  double process_sigma_per_sqrt_m_rad = 2.0 * std::numbers::pi / 180.0;  // 2 deg / sqrt(m)
  double rotation_noise_fraction = 0.05;                                 // 5 % of |rotation|
  // Observation noise of the interpolated ICC peak position.
  double measurement_sigma_rad = 1.0 * std::numbers::pi / 180.0;  // 1 deg
  double gate_chi2 = 3.84;                                        // 95 %, chi^2 with one degree of freedom
  int max_consecutive_rejections = 5;                             // decided: re-initialise after 5
  // Peaks are searched only within this of the predicted theta_delta: with
  // the rear half zeroed an along-route mismatch can raise a false peak near
  // 180 deg (docs/algorithms.md §4).
  double search_half_width_rad = 60.0 * std::numbers::pi / 180.0;
  // Converts an ICC image shift in columns to degrees: 360 / W.
  double degrees_per_column = 1.0;
};

enum class PeakChoice {
  kNearest,    // tracking: the peak nearest the predicted theta_delta (paper §3.5)
  kStrongest,  // (re-)initialisation: no trusted prediction yet
};

struct OrientationMeasurement {
  bool valid = false;
  double theta_delta_rad = 0.0;
  int references_used = 0;  // 2 normally, 1 when only one reference had a peak in the search window
};

// Paper §3.5's observation: from each of the two references bracketing the
// estimate the local maximum nearest `centre_rad` (kNearest) within
// +-search_half_width_rad of it, and their positions interpolated linearly by
// `fraction` (0 = behind, 1 = front). With kStrongest the strongest peak in
// the window of the nearer reference is taken, and from the other reference
// the peak nearest to that one. Shifts convert as
// theta_delta = -shift * degrees_per_column.
OrientationMeasurement selectOrientationMeasurement(std::span<const IccPeak> behind,
                                                    std::span<const IccPeak> front, double fraction,
                                                    double centre_rad, double search_half_width_rad,
                                                    double degrees_per_column,
                                                    PeakChoice choice = PeakChoice::kNearest);

enum class KalmanUpdateResult {
  kNoMeasurement,  // no peak in the search window: prediction only
  kAccepted,       // passed the gate, state updated
  kRejected,       // failed the gate, state unchanged
  kInitialised,    // first measurement: state set from it
  kReinitialised,  // the max_consecutive_rejections-th rejection in a row: state reset to it
};

class OrientationKalman {
 public:
  explicit OrientationKalman(OrientationKalmanParams params = {});

  void reset();  // back to uninitialised

  // Eq. 3: theta(d + dd) = theta(d) + dtheta_measured - dtheta_reference,
  // with dtheta_measured the odometry heading change now and
  // dtheta_reference the teach heading change over the same stretch of route
  // (between successive estimated positions, jumps included). delta_distance_m
  // (travelled, >= 0) scales the distance part of the process noise.
  void predict(double delta_heading_measured_rad, double delta_heading_reference_rad,
               double delta_distance_m = 0.0);

  // Observation update from the bracketing references' ICC peaks (see
  // selectOrientationMeasurement), searched around the prediction.
  KalmanUpdateResult update(std::span<const IccPeak> behind, std::span<const IccPeak> front, double fraction);
  // Observation update from a ready measurement of theta_delta.
  KalmanUpdateResult update(double measured_theta_delta_rad);

  bool initialised() const { return initialised_; }
  double theta_rad() const { return theta_rad_; }  // 0 until initialised
  double variance_rad2() const { return p_rad2_; }
  double measurementVariance_rad2() const { return r_rad2_; }
  // Innovation and its variance of the last update (for the gate's diagnostics).
  double lastInnovation_rad() const { return last_innovation_rad_; }
  double lastInnovationVariance_rad2() const { return last_s_rad2_; }
  int consecutiveRejections() const { return rejections_; }
  const OrientationKalmanParams& params() const { return params_; }

 private:
  OrientationKalmanParams params_;
  double r_rad2_;
  bool initialised_ = false;
  double theta_rad_ = 0.0;
  double p_rad2_ = 0.0;
  int rejections_ = 0;
  double last_innovation_rad_ = 0.0;
  double last_s_rad2_ = 0.0;
};

}  // namespace vigil::dsp
