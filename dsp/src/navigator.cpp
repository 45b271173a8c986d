#include "vigil/dsp/navigator.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace vigil::dsp {

namespace {
std::size_t idx(int i) {
  return static_cast<std::size_t>(i);
}
constexpr double kRadPerDeg = std::numbers::pi / 180.0;
}  // namespace

Navigator::Navigator(const RouteGeometry& route, const Unwarper& unwarper, NavigatorParams params)
    : route_(&route),
      params_(params),
      width_(unwarper.spec().width),
      height_(unwarper.spec().height),
      degrees_per_column_(360.0 / unwarper.spec().width),
      normaliser_(width_, height_, params.normalise),
      correlator_(width_, height_, params.masks),
      markov_(route,
              [&] {
                MarkovParams m = params.markov;
                m.degrees_per_column = 360.0 / unwarper.spec().width;
                return m;
              }()),
      kalman_([&] {
        OrientationKalmanParams k = params.kalman;
        k.degrees_per_column = 360.0 / unwarper.spec().width;
        return k;
      }()),
      steering_(params.steering),
      remap_(unwarper.mapX(), unwarper.mapY(), unwarper.inputSize(), params.frame_channels),
      grey_(height_, width_, CV_8UC1),
      normalised_(height_, width_, CV_32FC1),
      lambda_(idx(width_), 0.0f),
      spectra_(idx(kMaxReferences) * idx(correlator_.bins())) {
  if (unwarper.empty()) throw std::invalid_argument("Navigator: the unwarper is empty");
  if (route.empty()) throw std::invalid_argument("Navigator: the route has no references");
  if (params.markov.reference_window_count < 1 || params.markov.reference_window_count > kMaxReferences)
    throw std::invalid_argument("Navigator: reference window must hold 1.." + std::to_string(kMaxReferences) +
                                " references");
  params_.markov.degrees_per_column = degrees_per_column_;
  params_.kalman.degrees_per_column = degrees_per_column_;
  reset();
}

void Navigator::reset() {
  markov_.reset();
  kalman_.reset();
  previous_distance_m_ = markov_.estimate().distance_m;
  state_ = NavigationState{};
  state_.distance_m = previous_distance_m_;
}

void Navigator::preprocess(const cv::Mat& raw, cv::Mat& grey_panorama) {
  // Luma fused into the unwarp gather: equal to the paper's grey-then-unwarp
  // order (§3.2), on the panorama's pixels only.
  remap_.applyLuma(raw, grey_panorama);
}

void Navigator::computeReferenceSpectrum(const cv::Mat& grey_panorama, ReferenceSpectrum& out) {
  normaliser_.apply(grey_panorama, normalised_);
  correlator_.computeReferenceSpectrum(normalised_, out);
}

const NavigationState& Navigator::step(const cv::Mat& raw, const OdometryDelta& odometry,
                                       const ReferenceSpectra& references) {
  preprocess(raw, grey_);
  return stepPanorama(grey_, odometry, references);
}

int Navigator::findSlot(int reference_index) const {
  for (int s = 0; s < slot_count_; ++s)
    if (slots_[idx(s)].reference_index == reference_index) return s;
  return -1;
}

std::size_t Navigator::refinedPeaksNear(int slot, double centre_rad, std::span<IccPeak> out) const {
  if (slot < 0 || out.empty()) return 0;
  const Slot& s = slots_[idx(slot)];
  const std::span<const std::complex<float>> spectrum(spectra_.data() + idx(slot) * idx(correlator_.bins()),
                                                      idx(correlator_.bins()));
  if (!kalman_.initialised()) {
    // (Re-)initialisation looks at all peaks: refine them all (rare).
    std::size_t n = 0;
    for (; n < s.peak_count && n < out.size(); ++n) out[n] = correlator_.refinePeak(s.peaks[n], spectrum);
    return n;
  }
  // Tracking: the filter takes the peak agreeing with its prediction
  // (paper §3.5; the same rule as the Markov filter's); only that one needs
  // the (costlier) refinement.
  const IccPeak* chosen =
      peakAgreeingWith(std::span<const IccPeak>(s.peaks.data(), s.peak_count), centre_rad,
                       degrees_per_column_, params_.markov.orientation_tolerance_rad,
                       params_.kalman.search_half_width_rad + 2.0 * degrees_per_column_ * kRadPerDeg);
  if (chosen == nullptr) return 0;
  out[0] = correlator_.refinePeak(*chosen, spectrum);
  return 1;
}

const NavigationState& Navigator::stepPanorama(const cv::Mat& grey_panorama, const OdometryDelta& odometry,
                                               const ReferenceSpectra& references) {
  normaliser_.apply(grey_panorama, normalised_);
  correlator_.setMeasurement(normalised_);

  // Prediction (paper §3.4: shift by odometry). The orientation prior for the
  // observation follows eq. 3 with the route's heading change over the same
  // stretch; the Kalman prediction itself waits for the Markov update so that
  // its reference heading change includes the filter's jumps (algorithms.md §4).
  const double d_before = previous_distance_m_;
  markov_.predict(odometry.distance_m);
  const double theta_prior = kalman_.theta_rad() + odometry.heading_rad -
                             route_->headingChange(d_before, d_before + odometry.distance_m);

  // ICC against the reference window around the predicted position.
  const ReferenceWindow window = markov_.referenceWindow();
  // Each reference's peaks give the orientation relative to THAT reference;
  // the paper's "peak closest to the current theta_delta" (§3.4) compares them
  // with theta_delta relative to the route at the estimate, so shift them by
  // the taught heading difference. Without this, in a turn (references 5 deg
  // apart, 11 of them) the references ahead never match and the estimate
  // stalls at the start of the turn (seen in the closed-loop demo).
  const double heading_at_prior = route_->headingAt(d_before + odometry.distance_m);
  const double columns_per_rad = 180.0 / (std::numbers::pi * degrees_per_column_);
  slot_count_ = 0;
  double best_score = -1.0;
  for (int r = window.first; r <= window.last && slot_count_ < kMaxReferences; ++r) {
    const ReferenceSpectrum* spectrum = references.find(r);
    if (spectrum == nullptr) continue;
    const int s = slot_count_++;
    Slot& slot = slots_[idx(s)];
    slot.reference_index = r;
    correlator_.correlate(
        *spectrum, lambda_,
        std::span(spectra_.data() + idx(s) * idx(correlator_.bins()), idx(correlator_.bins())));
    slot.peak_count = findPeaks(lambda_, params_.peak_floor, slot.peaks);
    if (slot.peak_count > 0) best_score = std::max(best_score, slot.peaks[0].score);
    const double heading_offset_rad =
        std::remainder(route_->referenceHeading(r) - heading_at_prior, 2.0 * std::numbers::pi);
    for (std::size_t k = 0; k < slot.peak_count; ++k) {
      slot.peaks_at_estimate[k] = slot.peaks[k];
      slot.peaks_at_estimate[k].shift_columns =
          wrapShift(slot.peaks[k].shift_columns - heading_offset_rad * columns_per_rad, width_);
    }
    observations_[idx(s)] =
        ReferenceObservation{r, std::span<const IccPeak>(slot.peaks_at_estimate.data(), slot.peak_count)};
  }

  const bool observed = markov_.observe(
      std::span<const ReferenceObservation>(observations_.data(), idx(slot_count_)), theta_prior);
  const MarkovEstimate estimate = markov_.estimate();

  // Eq. 3 between successive estimated positions.
  kalman_.predict(odometry.heading_rad, route_->headingChange(d_before, estimate.distance_m),
                  std::abs(odometry.distance_m));
  std::array<IccPeak, kMaxPeaks> behind{};
  std::array<IccPeak, kMaxPeaks> front{};
  const std::size_t n_behind =
      refinedPeaksNear(findSlot(estimate.bracket.behind), kalman_.theta_rad(), behind);
  const std::size_t n_front = refinedPeaksNear(findSlot(estimate.bracket.front), kalman_.theta_rad(), front);
  const KalmanUpdateResult kalman_result =
      kalman_.update(std::span<const IccPeak>(behind.data(), n_behind),
                     std::span<const IccPeak>(front.data(), n_front), estimate.bracket.fraction);

  // The filter piles the mass that predicts past the last state onto it, and
  // the estimate (a mean within +-0.5 m) then sits a few cm short of it: the
  // histogram's peak reaching the end counts too.
  const bool end_of_route = estimate.distance_m >= route_->end_m() - params_.end_of_route_margin_m ||
                            estimate.peak_distance_m >= markov_.lastStateDistance_m() - 1e-9;
  SteeringCommand command{};
  if (!end_of_route && kalman_.initialised())
    command = steering_.compute(*route_, estimate.distance_m, kalman_.theta_rad());

  previous_distance_m_ = estimate.distance_m;
  state_.frame += 1;
  state_.distance_m = estimate.distance_m;
  state_.bracket_behind = estimate.bracket.behind;
  state_.bracket_front = estimate.bracket.front;
  state_.bracket_fraction = estimate.bracket.fraction;
  state_.theta_delta_rad = kalman_.theta_rad();
  state_.theta_variance_rad2 = kalman_.variance_rad2();
  state_.kalman_result = kalman_result;
  state_.localiser_observed = observed;
  state_.confidence_mass = estimate.peak_mass;
  state_.confidence_peak_ratio = estimate.peak_ratio;
  state_.references_correlated = slot_count_;
  state_.best_score = best_score;
  state_.linear_mps = command.linear_mps;
  state_.angular_radps = command.angular_radps;
  state_.tight_turn = command.tight_turn;
  state_.end_of_route = end_of_route;
  return state_;
}

}  // namespace vigil::dsp
