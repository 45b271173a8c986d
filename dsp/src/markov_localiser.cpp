#include "vigil/dsp/markov_localiser.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

namespace vigil::dsp {

namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr double kIndexEps = 1e-9;

std::size_t at(int i) {
  return static_cast<std::size_t>(i);
}

}  // namespace

MarkovLocaliser::MarkovLocaliser(const RouteGeometry& route, MarkovParams params)
    : route_(&route), params_(params) {
  if (route.empty()) throw std::invalid_argument("Markov localiser needs a route with references");
  if (!(params_.state_spacing_m > 0.0) || !(params_.window_half_width_m >= params_.state_spacing_m)) {
    throw std::invalid_argument("Markov localiser: need state_spacing_m > 0 and window_half_width_m >= it");
  }
  if (params_.max_observations < 1) throw std::invalid_argument("Markov localiser: max_observations < 1");
  const int half =
      static_cast<int>(std::ceil(params_.window_half_width_m / params_.state_spacing_m - kIndexEps));
  size_ = 2 * half + 1;
  centre_ = half;
  last_state_ = static_cast<int>(std::floor(route.length_m() / params_.state_spacing_m + kIndexEps));
  p_.assign(at(size_), 0.0);
  scratch_.assign(at(size_), 0.0);
  kernel_.assign(at(size_), 0.0);
  obs_distance_m_.assign(at(params_.max_observations), 0.0);
  obs_score_.assign(at(params_.max_observations), 0.0);
  reset();
}

void MarkovLocaliser::reset() {
  reset(route_->start_m());
}

void MarkovLocaliser::reset(double start_distance_m) {
  const double k = std::round((start_distance_m - route_->start_m()) / params_.state_spacing_m);
  const int start_state = std::clamp(static_cast<int>(k), 0, last_state_);
  k0_ = start_state - centre_;
  std::fill(p_.begin(), p_.end(), 0.0);
  p_[at(centre_)] = 1.0;
}

double MarkovLocaliser::windowStart_m() const {
  return stateDistance(0);
}

double MarkovLocaliser::stateDistance(int window_index) const {
  return route_->start_m() + static_cast<double>(k0_ + window_index) * params_.state_spacing_m;
}

void MarkovLocaliser::predict(double delta_d_m) {
  if (!std::isfinite(delta_d_m)) return;
  const double shift_states = delta_d_m / params_.state_spacing_m;
  // Bounded so that an absurd odometry value cannot overflow the index; any
  // jump beyond the route collapses onto its end in clampToRoute().
  const double bound = static_cast<double>(last_state_ + 2 * size_);
  const double whole = std::clamp(std::floor(shift_states), -bound, bound);
  const double f = shift_states - whole;  // [0, 1)
  // The whole part of the shift only relabels the window (no data moves).
  k0_ += static_cast<int>(whole);
  // The fractional part by linear interpolation between neighbouring states
  // (docs/algorithms.md §3: rounding each step to whole states made 5 cm
  // steps run 40 % fast). q[j] = (1-f) p[j] + f p[j-1], in place from the top.
  if (f > 0.0) {
    for (int j = size_ - 1; j > 0; --j) p_[at(j)] = (1.0 - f) * p_[at(j)] + f * p_[at(j - 1)];
    p_[0] *= (1.0 - f);
  }
  // The interpolation kernel {1-f, f} already has variance f(1-f) states^2:
  // add only what remains of the decided sigma = 0.02 m + 0.1 |delta_d|.
  const double sigma_states =
      (params_.blur_sigma_base_m + params_.blur_sigma_per_m * std::abs(delta_d_m)) / params_.state_spacing_m;
  const double remaining = sigma_states * sigma_states - f * (1.0 - f);
  if (remaining > 0.0) blur(remaining);
  clampToRoute();
  normalise();
  recentre();
}

void MarkovLocaliser::blur(double variance_states2) {
  int radius = 1;
  if (variance_states2 <= 0.5) {
    // Below ~0.7 states a sampled Gaussian misstates its own variance; the
    // three-tap kernel {v/2, 1-v, v/2} has variance exactly v.
    kernel_[0] = 0.5 * variance_states2;
    kernel_[1] = 1.0 - variance_states2;
    kernel_[2] = 0.5 * variance_states2;
  } else {
    const double sigma = std::sqrt(variance_states2);
    radius = std::min(centre_, static_cast<int>(std::ceil(4.0 * sigma)));
    double sum = 0.0;
    for (int i = -radius; i <= radius; ++i) {
      const double w = std::exp(-0.5 * static_cast<double>(i * i) / variance_states2);
      kernel_[at(i + radius)] = w;
      sum += w;
    }
    for (int i = 0; i <= 2 * radius; ++i) kernel_[at(i)] /= sum;
  }
  for (int j = 0; j < size_; ++j) {
    double acc = 0.0;
    const int lo = std::max(0, j - radius);
    const int hi = std::min(size_ - 1, j + radius);
    for (int i = lo; i <= hi; ++i) acc += kernel_[at(j - i + radius)] * p_[at(i)];
    scratch_[at(j)] = acc;
  }
  std::copy(scratch_.begin(), scratch_.end(), p_.begin());
}

void MarkovLocaliser::clampToRoute() {
  // States before the route's start or beyond its end do not exist: their
  // mass goes to the first / last state (the robot starts at the start and
  // stops at the end, odometry error notwithstanding).
  const int j_start = -k0_;
  const int j_end = last_state_ - k0_;
  if (j_end < 0 || j_start > size_ - 1) {
    // The whole window left the route (a jump of more than 2 m): collapse.
    double total = 0.0;
    for (double v : p_) total += v;
    std::fill(p_.begin(), p_.end(), 0.0);
    k0_ = (j_end < 0 ? last_state_ : 0) - centre_;
    p_[at(centre_)] = total;
    return;
  }
  for (int j = 0; j < std::min(j_start, size_); ++j) {
    p_[at(j_start)] += p_[at(j)];
    p_[at(j)] = 0.0;
  }
  for (int j = std::max(j_end + 1, 0); j < size_; ++j) {
    p_[at(j_end)] += p_[at(j)];
    p_[at(j)] = 0.0;
  }
}

void MarkovLocaliser::normalise() {
  double sum = 0.0;
  for (double v : p_) sum += v;
  if (!(sum > 0.0) || !std::isfinite(sum)) {
    // Degenerate (cannot happen with c > 0): keep the window, make it certain
    // at its centre rather than propagate NaN.
    std::fill(p_.begin(), p_.end(), 0.0);
    p_[at(centre_)] = 1.0;
    clampToRoute();
    return;
  }
  const double inv = 1.0 / sum;
  for (double& v : p_) v *= inv;
}

int MarkovLocaliser::peakIndex() const {
  return static_cast<int>(std::max_element(p_.begin(), p_.end()) - p_.begin());
}

void MarkovLocaliser::recentre() {
  // Keep the window centred on the most likely state (paper §3.4: only a
  // local neighbourhood of states is considered); mass that falls off the far
  // end is beyond +-2 m of the peak and dropped.
  const int delta = peakIndex() - centre_;
  if (delta == 0) return;
  if (delta > 0) {
    for (int j = 0; j < size_; ++j) p_[at(j)] = j + delta < size_ ? p_[at(j + delta)] : 0.0;
  } else {
    for (int j = size_ - 1; j >= 0; --j) p_[at(j)] = j + delta >= 0 ? p_[at(j + delta)] : 0.0;
  }
  k0_ += delta;
  normalise();
}

double MarkovLocaliser::observationScore(std::span<const IccPeak> peaks, double theta_delta_rad,
                                         double orientation_tolerance_rad, double degrees_per_column) {
  // Paper §3.4: of a reference's local maxima, the one that agrees with the
  // current theta_delta estimate decides its score.
  const IccPeak* peak = peakAgreeingWith(peaks, theta_delta_rad, degrees_per_column,
                                         orientation_tolerance_rad, std::numeric_limits<double>::infinity());
  // A correlation below zero is no evidence at all, not negative evidence.
  return peak != nullptr ? std::max(peak->score, 0.0) : 0.0;
}

bool MarkovLocaliser::observe(std::span<const ReferenceObservation> observations, double theta_delta_rad) {
  if (!std::isfinite(theta_delta_rad)) return false;
  // Per reference: distance along the route and score, sorted by distance
  // (insertion sort: a dozen entries, no allocation).
  int m = 0;
  const int n_refs = route_->referenceCount();
  for (const ReferenceObservation& o : observations) {
    if (m == params_.max_observations) break;
    if (o.reference_index < 0 || o.reference_index >= n_refs) continue;
    const double d = route_->referenceDistance(o.reference_index);
    const double s = observationScore(o.peaks, theta_delta_rad, params_.orientation_tolerance_rad,
                                      params_.degrees_per_column);
    int i = m;
    while (i > 0 && obs_distance_m_[at(i - 1)] > d) {
      obs_distance_m_[at(i)] = obs_distance_m_[at(i - 1)];
      obs_score_[at(i)] = obs_score_[at(i - 1)];
      --i;
    }
    obs_distance_m_[at(i)] = d;
    obs_score_[at(i)] = s;
    ++m;
  }
  if (m == 0) return false;
  double max_score = 0.0;
  for (int i = 0; i < m; ++i) max_score = std::max(max_score, obs_score_[at(i)]);
  if (!(max_score > 0.0)) return false;

  // Per state: linear interpolation of the scores of the observed references
  // behind and in front of it (paper §3.4). States outside the observed span
  // get score 0: no evidence is not evidence for a state. Written into
  // scratch_, states ascending, so one forward walk finds the segments.
  const double d_first = obs_distance_m_[0];
  const double d_last = obs_distance_m_[at(m - 1)];
  const double tol = 1e-9;
  int seg = 0;
  double score_sum = 0.0;
  for (int j = 0; j < size_; ++j) {
    const double x = stateDistance(j);
    double s = 0.0;
    if (x >= d_first - tol && x <= d_last + tol) {
      while (seg + 1 < m && obs_distance_m_[at(seg + 1)] <= x) ++seg;  // last reference at or behind x
      if (seg + 1 >= m) {
        s = obs_score_[at(m - 1)];
      } else {
        const double d0 = obs_distance_m_[at(seg)];
        const double d1 = obs_distance_m_[at(seg + 1)];
        const double frac = d1 > d0 ? std::clamp((x - d0) / (d1 - d0), 0.0, 1.0) : 0.0;
        s = (1.0 - frac) * obs_score_[at(seg)] + frac * obs_score_[at(seg + 1)];
      }
    }
    scratch_[at(j)] = s;
    score_sum += s;
  }
  const double scale = params_.normalisation == LikelihoodNormalisation::kMax
                           ? 1.0 / max_score
                           : (score_sum > 0.0 ? 1.0 / score_sum : 0.0);
  // Likelihood = normalised score + c; renormalising the likelihood is a
  // constant factor that the posterior's normalisation absorbs.
  for (int j = 0; j < size_; ++j) {
    p_[at(j)] *= scratch_[at(j)] * scale + params_.likelihood_constant;
  }
  normalise();
  recentre();
  return true;
}

MarkovEstimate MarkovLocaliser::estimate() const {
  MarkovEstimate e;
  const int peak = peakIndex();
  e.peak_distance_m = stateDistance(peak);
  // The histogram peak refined to a fraction of a state by a parabola through
  // the three states around it, and the mean taken over +-0.5 m of it with
  // the edge states weighted by how much of their 7 cm cell lies inside.
  // Whole states only would bias a broad posterior by up to half a state
  // towards the side of the discrete maximum.
  const double spacing = params_.state_spacing_m;
  double offset = 0.0;
  if (peak > 0 && peak < size_ - 1) {
    const double a = p_[at(peak - 1)];
    const double b = p_[at(peak)];
    const double c = p_[at(peak + 1)];
    const double denom = a - 2.0 * b + c;
    if (denom < 0.0) offset = std::clamp(0.5 * (a - c) / denom, -0.5, 0.5);
  }
  const double lo = e.peak_distance_m + offset * spacing - params_.estimate_half_window_m;
  const double hi = e.peak_distance_m + offset * spacing + params_.estimate_half_window_m;
  const int mean_half = static_cast<int>(std::ceil(params_.estimate_half_window_m / spacing)) + 1;
  const int conf_half = static_cast<int>(std::floor(params_.confidence_half_window_m / spacing + kIndexEps));
  double mass = 0.0;
  double moment = 0.0;
  for (int j = std::max(0, peak - mean_half); j <= std::min(size_ - 1, peak + mean_half); ++j) {
    const double x = stateDistance(j);
    const double w =
        std::clamp((std::min(x + 0.5 * spacing, hi) - std::max(x - 0.5 * spacing, lo)) / spacing, 0.0, 1.0);
    mass += w * p_[at(j)];
    moment += w * p_[at(j)] * x;
  }
  e.distance_m = mass > 0.0 ? moment / mass : e.peak_distance_m;
  for (int j = std::max(0, peak - conf_half); j <= std::min(size_ - 1, peak + conf_half); ++j)
    e.peak_mass += p_[at(j)];
  double second = 0.0;
  for (int j = 0; j < size_; ++j) {
    if (std::abs(j - peak) <= conf_half) continue;
    const double v = p_[at(j)];
    const bool left_lower = j == 0 || v > p_[at(j - 1)];
    const bool right_not_higher = j == size_ - 1 || v >= p_[at(j + 1)];
    if (v > 0.0 && left_lower && right_not_higher) second = std::max(second, v);
  }
  e.peak_ratio = second > 0.0 ? p_[at(peak)] / second : std::numeric_limits<double>::infinity();
  e.bracket = route_->bracket(e.distance_m);
  return e;
}

ReferenceWindow MarkovLocaliser::referenceWindow(int count) const {
  const int n = route_->referenceCount();
  const int c = std::clamp(count, 1, n);
  const int centre = route_->nearestReference(estimate().distance_m);
  const int first = std::clamp(centre - c / 2, 0, n - c);
  return {first, first + c - 1};
}

}  // namespace vigil::dsp
