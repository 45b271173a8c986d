#pragma once
// One patrol frame of the navigation core (paper §3, Fig. 2;
// docs/architecture.md "Data flow of one patrol frame"):
//
//   raw frame -> unwarp -> grey -> patch-normalise -> row FFTs
//     -> ICC against the references around the current position
//     -> peaks -> Markov along-route update -> orientation Kalman update
//     -> omega = -kappa * theta_delta + feed-forward, v from the route ahead
//
// Every buffer is allocated in the constructor: step() does not allocate
// (tests/unit/test_no_allocation.cpp counts). Not thread-safe: it belongs to
// the control task.
#include <array>
#include <complex>
#include <cstdint>
#include <span>
#include <type_traits>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/icc.hpp"
#include "vigil/dsp/markov_localiser.hpp"
#include "vigil/dsp/orientation_kalman.hpp"
#include "vigil/dsp/patch_normalise.hpp"
#include "vigil/dsp/remap.hpp"
#include "vigil/dsp/route_model.hpp"
#include "vigil/dsp/steering.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace vigil::dsp {

// Where the control task finds the spectra of loaded references. A lower
// priority task keeps the window around the robot loaded; a reference that is
// not (yet) loaded is simply not observed this frame.
class ReferenceSpectra {
 public:
  virtual ~ReferenceSpectra() = default;
  virtual const ReferenceSpectrum* find(int reference_index) const = 0;
};

// All spectra in memory: tools, tests, short routes.
class InMemoryReferenceSpectra final : public ReferenceSpectra {
 public:
  std::vector<ReferenceSpectrum>& spectra() { return spectra_; }
  const ReferenceSpectrum* find(int reference_index) const override {
    if (reference_index < 0 || static_cast<std::size_t>(reference_index) >= spectra_.size()) return nullptr;
    const ReferenceSpectrum& s = spectra_[static_cast<std::size_t>(reference_index)];
    return s.empty() ? nullptr : &s;
  }

 private:
  std::vector<ReferenceSpectrum> spectra_;
};

struct NavigatorParams {
  PatchNormaliseParams normalise;
  IccMasks masks;
  MarkovParams markov;
  OrientationKalmanParams kalman;
  SteeringParams steering;
  int frame_channels = 3;               // raw frames: 3 (BGR), 4 (BGRA) or 1 (grey)
  float peak_floor = 0.0f;              // ICC peaks at or below this are ignored
  double end_of_route_margin_m = 0.05;  // stop when the estimate is this close to the last reference
};

// Odometry since the previous frame.
struct OdometryDelta {
  double distance_m = 0.0;   // signed distance travelled
  double heading_rad = 0.0;  // heading change, counter-clockwise positive
};

// The outcome of one frame: plain data, published to the other tasks.
struct NavigationState {
  std::uint64_t frame = 0;
  double distance_m = 0.0;  // estimated distance along the route
  int bracket_behind = 0;   // references bracketing distance_m
  int bracket_front = 0;
  double bracket_fraction = 0.0;
  double theta_delta_rad = 0.0;  // relative orientation estimate
  double theta_variance_rad2 = 0.0;
  KalmanUpdateResult kalman_result = KalmanUpdateResult::kNoMeasurement;
  bool localiser_observed = false;  // the Markov filter took an observation this frame
  double confidence_mass = 0.0;     // posterior mass within +-14 cm of the peak
  double confidence_peak_ratio = 0.0;
  int references_correlated = 0;
  double best_score = 0.0;  // highest ICC peak this frame
  double linear_mps = 0.0;  // the command for the base
  double angular_radps = 0.0;
  bool tight_turn = false;
  bool end_of_route = false;
};
static_assert(std::is_trivially_copyable_v<NavigationState>);

class Navigator {
 public:
  static constexpr int kMaxReferences = 32;  // window capacity (11 by default)
  static constexpr int kMaxPeaks = 8;        // peaks kept per reference

  // `route` must outlive the navigator. The unwarper's map is copied into a
  // lookup table; the panorama size is the unwarper's.
  Navigator(const RouteGeometry& route, const Unwarper& unwarper, NavigatorParams params = {});

  // Back to the start of the route, orientation unknown.
  void reset();

  // The front end shared with teaching: raw frame (params().frame_channels
  // channels, the unwarper's input size) -> grey panorama (CV_8UC1).
  void preprocess(const cv::Mat& raw, cv::Mat& grey_panorama);
  // A reference's spectrum from its grey panorama (route-load time).
  void computeReferenceSpectrum(const cv::Mat& grey_panorama, ReferenceSpectrum& out);

  // The last frame's per-reference peaks as the localiser saw them (relative
  // to the route heading at the prediction), for diagnostics and telemetry.
  std::span<const ReferenceObservation> observations() const {
    return {observations_.data(), static_cast<std::size_t>(slot_count_)};
  }

  // One patrol frame from a raw camera image.
  const NavigationState& step(const cv::Mat& raw, const OdometryDelta& odometry,
                              const ReferenceSpectra& references);
  // The same from an already unwarped grey panorama.
  const NavigationState& stepPanorama(const cv::Mat& grey_panorama, const OdometryDelta& odometry,
                                      const ReferenceSpectra& references);

  const NavigationState& state() const { return state_; }
  const cv::Mat& greyPanorama() const { return grey_; }
  const MarkovLocaliser& localiser() const { return markov_; }
  const OrientationKalman& kalman() const { return kalman_; }
  const NavigatorParams& params() const { return params_; }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  struct Slot {
    int reference_index = -1;
    std::size_t peak_count = 0;
    std::array<IccPeak, kMaxPeaks> peaks{};
    // The same peaks expressed relative to the route heading at the predicted
    // position (for the Markov filter's orientation-consistent choice).
    std::array<IccPeak, kMaxPeaks> peaks_at_estimate{};
  };
  int findSlot(int reference_index) const;
  // Peaks of a slot refined on its saved spectrum, those within the Kalman
  // search window of `centre_rad`, into `out`; returns how many.
  std::size_t refinedPeaksNear(int slot, double centre_rad, std::span<IccPeak> out) const;

  const RouteGeometry* route_;
  NavigatorParams params_;
  int width_;
  int height_;
  double degrees_per_column_;
  PatchNormaliser normaliser_;
  Correlator correlator_;
  MarkovLocaliser markov_;
  OrientationKalman kalman_;
  SteeringController steering_;
  BilinearRemap remap_;  // the unwarper's map, as a table that never allocates
  cv::Mat grey_;
  cv::Mat normalised_;
  std::vector<float> lambda_;
  std::vector<std::complex<float>> spectra_;  // kMaxReferences x bins
  std::array<Slot, kMaxReferences> slots_{};
  std::array<ReferenceObservation, kMaxReferences> observations_{};
  int slot_count_ = 0;
  double previous_distance_m_ = 0.0;
  NavigationState state_{};
};

}  // namespace vigil::dsp
