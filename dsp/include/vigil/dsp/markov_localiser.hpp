#pragma once
// Along-route Markov localisation (paper §3.4; docs/algorithms.md §3).
//
// The state is the odometry distance d along the taught route, discretised
// every 7 cm. Only a window of states (+-2 m) around the most likely one is
// kept; the robot always starts at the route's start (no global
// localisation). All buffers are allocated in the constructor; predict(),
// observe() and the queries do not allocate.
#include <cstddef>
#include <numbers>
#include <span>
#include <vector>

#include "vigil/dsp/icc.hpp"
#include "vigil/dsp/route_model.hpp"

namespace vigil::dsp {

enum class LikelihoodNormalisation {
  kMax,  // score / max score: the prototype's choice that worked with c = 0.2
  kSum,  // scores normalised to sum 1 over the window (then c must be much smaller)
};

struct MarkovParams {
  double state_spacing_m = 0.07;     // paper §3.4
  double window_half_width_m = 2.0;  // decided, docs/algorithms.md §3
  // Prediction blur: sigma = blur_sigma_base_m + blur_sigma_per_m * |delta_d| (decided).
  double blur_sigma_base_m = 0.02;
  double blur_sigma_per_m = 0.1;
  // Observation likelihood = normalised score + c, renormalised (paper §3.4:
  // the larger c, the less trust in the observations).
  LikelihoodNormalisation normalisation = LikelihoodNormalisation::kMax;
  double likelihood_constant = 0.2;
  double estimate_half_window_m = 0.5;     // estimate = posterior mean within this of the peak
  double confidence_half_window_m = 0.14;  // confidence = posterior mass within this of the peak
  int reference_window_count = 11;         // paper §3.4: ICC against 11 references
  // A reference's score is that of its peak agreeing with theta_delta:
  // the strongest within this of it, else the nearest (peakAgreeingWith).
  double orientation_tolerance_rad = 15.0 * std::numbers::pi / 180.0;
  int max_observations = 32;  // capacity of observe()'s scratch; extra ones are ignored
  // Converts an ICC image shift in columns to degrees: 360 / W (W = 360 by default).
  double degrees_per_column = 1.0;
};

// One reference image's ICC result for the current frame. `peaks` are the
// local maxima of its correlation (vigil::dsp::findPeaks), in image-shift
// columns; theta_delta = -shift * degrees_per_column.
struct ReferenceObservation {
  int reference_index = 0;
  std::span<const IccPeak> peaks;
};

struct MarkovEstimate {
  double distance_m = 0.0;       // posterior mean within +-estimate_half_window_m of the peak
  double peak_distance_m = 0.0;  // the histogram's most likely state
  RouteBracket bracket;          // references behind / in front of distance_m, fraction between
  double peak_mass = 0.0;        // posterior mass within +-confidence_half_window_m of the peak
  // Peak probability over the highest local maximum outside
  // +-confidence_half_window_m of the peak; +infinity when there is none.
  double peak_ratio = 0.0;
};

struct ReferenceWindow {
  int first = 0;  // inclusive
  int last = 0;   // inclusive
  int count() const { return last - first + 1; }
};

class MarkovLocaliser {
 public:
  // `route` must outlive the localiser.
  explicit MarkovLocaliser(const RouteGeometry& route, MarkovParams params = {});

  // All mass on the state at `start_distance_m` (the route's start by
  // default: the robot always starts there).
  void reset();
  void reset(double start_distance_m);

  // Odometry prediction over a distance travelled delta_d_m (may be negative).
  void predict(double delta_d_m);

  // Observation update from the ICC peaks of the references around the
  // estimate (normally referenceWindow()), given the current theta_delta
  // estimate (rad). Returns false (and leaves the posterior unchanged) when
  // nothing usable was observed.
  bool observe(std::span<const ReferenceObservation> observations, double theta_delta_rad);

  MarkovEstimate estimate() const;
  // The `count` references centred on the estimate, clamped to the route.
  ReferenceWindow referenceWindow(int count) const;
  ReferenceWindow referenceWindow() const { return referenceWindow(params_.reference_window_count); }

  // The kept window of states: probability of state j is at distance
  // windowStart_m() + j * state_spacing_m.
  std::span<const double> probabilities() const { return p_; }
  double windowStart_m() const;
  // Distance of the last state on the route (the route length rounded down
  // to whole states): where mass that predicts past the end piles up.
  double lastStateDistance_m() const { return last_state_ * params_.state_spacing_m; }
  double stateDistance(int window_index) const;
  const MarkovParams& params() const { return params_; }
  const RouteGeometry& route() const { return *route_; }

 private:
  int peakIndex() const;
  void clampToRoute();
  void recentre();
  void normalise();
  void blur(double variance_states2);
  static double observationScore(std::span<const IccPeak> peaks, double theta_delta_rad,
                                 double orientation_tolerance_rad, double degrees_per_column);

  const RouteGeometry* route_;
  MarkovParams params_;
  int size_ = 0;           // number of states in the window (odd)
  int centre_ = 0;         // window index the peak is kept at
  int k0_ = 0;             // global state index of window slot 0 (state k is at route start + k * spacing)
  int last_state_ = 0;     // global index of the last state on the route
  std::vector<double> p_;  // size_
  std::vector<double> scratch_;         // size_
  std::vector<double> kernel_;          // size_ (the blur never needs a wider kernel)
  std::vector<double> obs_distance_m_;  // max_observations
  std::vector<double> obs_score_;       // max_observations
};

}  // namespace vigil::dsp
