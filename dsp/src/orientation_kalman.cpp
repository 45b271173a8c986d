#include "vigil/dsp/orientation_kalman.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "vigil/dsp/route_model.hpp"

namespace vigil::dsp {

namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

struct PickedPeak {
  bool found = false;
  double theta_rad = 0.0;
};

// theta_delta of a peak: the navigation uses theta_delta = -image shift
// (docs/algorithms.md, "Coordinates and conventions").
double peakTheta(const IccPeak& peak, double degrees_per_column) {
  return wrapToPi(-peak.shift_columns * degrees_per_column * kDegToRad);
}

PickedPeak pick(std::span<const IccPeak> peaks, double centre_rad, double half_width_rad,
                double degrees_per_column, PeakChoice choice) {
  PickedPeak best;
  double best_key = 0.0;
  for (const IccPeak& peak : peaks) {
    const double theta = peakTheta(peak, degrees_per_column);
    const double diff = std::abs(wrapToPi(theta - centre_rad));
    if (diff > half_width_rad) continue;
    const double key = choice == PeakChoice::kNearest ? -diff : peak.score;
    if (!best.found || key > best_key) {
      best = {true, theta};
      best_key = key;
    }
  }
  return best;
}

}  // namespace

OrientationMeasurement selectOrientationMeasurement(std::span<const IccPeak> behind,
                                                    std::span<const IccPeak> front, double fraction,
                                                    double centre_rad, double search_half_width_rad,
                                                    double degrees_per_column, PeakChoice choice) {
  const double f = std::clamp(fraction, 0.0, 1.0);
  PickedPeak b;
  PickedPeak a;  // a = ahead (front)
  if (choice == PeakChoice::kNearest) {
    b = pick(behind, centre_rad, search_half_width_rad, degrees_per_column, PeakChoice::kNearest);
    a = pick(front, centre_rad, search_half_width_rad, degrees_per_column, PeakChoice::kNearest);
  } else {
    // No trusted prediction: the strongest peak of the nearer reference
    // anchors the measurement, and the other reference contributes the peak
    // nearest to it, so that two unrelated maxima are never averaged.
    const bool behind_nearer = f <= 0.5;
    std::span<const IccPeak> nearer = behind_nearer ? behind : front;
    std::span<const IccPeak> farther = behind_nearer ? front : behind;
    PickedPeak anchor =
        pick(nearer, centre_rad, search_half_width_rad, degrees_per_column, PeakChoice::kStrongest);
    PickedPeak other;
    if (anchor.found) {
      other =
          pick(farther, anchor.theta_rad, search_half_width_rad, degrees_per_column, PeakChoice::kNearest);
    } else {
      other = pick(farther, centre_rad, search_half_width_rad, degrees_per_column, PeakChoice::kStrongest);
    }
    b = behind_nearer ? anchor : other;
    a = behind_nearer ? other : anchor;
  }
  OrientationMeasurement m;
  if (b.found && a.found) {
    // Paper §3.5: linear interpolation of the two maxima positions (on the
    // circle, so that +179 and -179 deg average to 180, not 0).
    m = {true, wrapToPi(b.theta_rad + f * wrapToPi(a.theta_rad - b.theta_rad)), 2};
  } else if (b.found) {
    m = {true, b.theta_rad, 1};
  } else if (a.found) {
    m = {true, a.theta_rad, 1};
  }
  return m;
}

OrientationKalman::OrientationKalman(OrientationKalmanParams params)
    : params_(params), r_rad2_(params.measurement_sigma_rad * params.measurement_sigma_rad) {
  reset();
}

void OrientationKalman::reset() {
  initialised_ = false;
  theta_rad_ = 0.0;
  p_rad2_ = 0.0;
  rejections_ = 0;
  last_innovation_rad_ = 0.0;
  last_s_rad2_ = 0.0;
}

void OrientationKalman::predict(double delta_heading_measured_rad, double delta_heading_reference_rad,
                                double delta_distance_m) {
  if (!initialised_) return;  // the filter starts from its first measurement (docs/algorithms.md §4)
  // Eq. 3.
  theta_rad_ = wrapToPi(theta_rad_ + delta_heading_measured_rad - delta_heading_reference_rad);
  const double rot_m = params_.rotation_noise_fraction * delta_heading_measured_rad;
  const double rot_ref = params_.rotation_noise_fraction * delta_heading_reference_rad;
  p_rad2_ += params_.process_sigma_per_step_rad * params_.process_sigma_per_step_rad +
             params_.process_sigma_per_sqrt_m_rad * params_.process_sigma_per_sqrt_m_rad *
                 std::abs(delta_distance_m) +
             rot_m * rot_m + rot_ref * rot_ref;
}

KalmanUpdateResult OrientationKalman::update(std::span<const IccPeak> behind, std::span<const IccPeak> front,
                                             double fraction) {
  const OrientationMeasurement m = selectOrientationMeasurement(
      behind, front, fraction, theta_rad_, params_.search_half_width_rad, params_.degrees_per_column,
      initialised_ ? PeakChoice::kNearest : PeakChoice::kStrongest);
  if (!m.valid) return KalmanUpdateResult::kNoMeasurement;
  const double predicted_rad = theta_rad_;
  const KalmanUpdateResult r = update(m.theta_delta_rad);
  if (r == KalmanUpdateResult::kReinitialised) {
    // The nearest peak kept failing the gate: the prediction is not to be
    // trusted, so restart from the strongest peaks instead.
    const OrientationMeasurement strongest =
        selectOrientationMeasurement(behind, front, fraction, predicted_rad, params_.search_half_width_rad,
                                     params_.degrees_per_column, PeakChoice::kStrongest);
    if (strongest.valid) theta_rad_ = strongest.theta_delta_rad;
  }
  return r;
}

KalmanUpdateResult OrientationKalman::update(double measured_theta_delta_rad) {
  if (!std::isfinite(measured_theta_delta_rad)) return KalmanUpdateResult::kNoMeasurement;
  const double z = wrapToPi(measured_theta_delta_rad);
  if (!initialised_) {
    initialised_ = true;
    theta_rad_ = z;
    p_rad2_ = r_rad2_;
    rejections_ = 0;
    last_innovation_rad_ = 0.0;
    last_s_rad2_ = 0.0;
    return KalmanUpdateResult::kInitialised;
  }
  const double nu = wrapToPi(z - theta_rad_);
  const double s = p_rad2_ + r_rad2_;
  last_innovation_rad_ = nu;
  last_s_rad2_ = s;
  // 95 % validation gate, chi^2 with one degree of freedom (paper §3.5).
  if (nu * nu / s < params_.gate_chi2) {
    const double k = p_rad2_ / s;
    theta_rad_ = wrapToPi(theta_rad_ + k * nu);
    p_rad2_ = (1.0 - k) * p_rad2_;
    rejections_ = 0;
    return KalmanUpdateResult::kAccepted;
  }
  ++rejections_;
  if (rejections_ >= params_.max_consecutive_rejections) {
    // Never lock out (docs/algorithms.md §4): after 5 rejections in a row the
    // prediction, not the measurements, is what is wrong.
    theta_rad_ = z;
    p_rad2_ = r_rad2_;
    rejections_ = 0;
    return KalmanUpdateResult::kReinitialised;
  }
  return KalmanUpdateResult::kRejected;
}

}  // namespace vigil::dsp
