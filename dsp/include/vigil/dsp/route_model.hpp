#pragma once
// The taught route as the patrol filters see it (paper §3.4–3.6;
// docs/algorithms.md §3–5): which teach frames become reference images, and
// the teach run's odometry geometry along the route (distance, heading).
//
// Distances are odometry distances along the route from its start; headings
// are odometry headings, positive counter-clockwise (docs/algorithms.md,
// "Coordinates and conventions").
#include <cstddef>
#include <span>
#include <vector>

#include "vigil/dsp/expected.hpp"

namespace vigil::dsp {

struct OdometryPose {
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;
};

// The teach odometry pose of one reference image.
struct ReferencePose {
  double distance_m = 0.0;  // odometry distance along the route from its start
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;
};

// Wraps an angle into (-pi, pi].
double wrapToPi(double angle_rad);

enum class ReferencePolicy {
  // Paper §3.4: consecutive references at most max_spacing_m and
  // max_rotation_deg apart by odometry.
  kMaxSeparation,
  // The paper's experiments: one every fixed_spacing_m (the rotation limit
  // still applies, so turning on the spot keeps producing references).
  kFixedSpacing,
};

struct ReferenceSelectorParams {
  ReferencePolicy policy = ReferencePolicy::kMaxSeparation;
  double max_spacing_m = 0.35;    // paper §3.4
  double max_rotation_deg = 5.0;  // paper §3.4
  double fixed_spacing_m = 0.07;  // paper §6 experiments: a reference every 7 cm
};

// Decides during teaching, frame by frame, whether the current frame becomes
// a reference. The first frame always does. No allocation.
class ReferenceSelector {
 public:
  explicit ReferenceSelector(ReferenceSelectorParams params = {});

  // Forgets everything; the next update() is the route's first frame.
  void reset();

  // Feeds the odometry pose of the current teach frame. Returns true when
  // this frame is to be stored as a reference; then `taken` (if given) gets
  // its ReferencePose.
  bool update(const OdometryPose& pose, ReferencePose* taken = nullptr);

  // The last frame fed, as a ReferencePose: what the route store keeps as the
  // final reference when teaching ends between two selections, so that the
  // route reaches its true end.
  ReferencePose current() const {
    return {distance_m_, previous_pose_.x_m, previous_pose_.y_m, previous_pose_.heading_rad};
  }
  // Odometry distance travelled since the first frame.
  double distance_m() const { return distance_m_; }
  int referencesTaken() const { return references_taken_; }
  // Valid once referencesTaken() > 0.
  const ReferencePose& lastReference() const { return last_reference_; }
  const ReferenceSelectorParams& params() const { return params_; }

 private:
  ReferenceSelectorParams params_;
  bool started_ = false;
  OdometryPose previous_pose_{};
  double distance_m_ = 0.0;
  double unwrapped_heading_rad_ = 0.0;
  double last_step_m_ = 0.0;
  double last_step_rad_ = 0.0;
  int references_taken_ = 0;
  ReferencePose last_reference_{};
  double last_reference_unwrapped_heading_rad_ = 0.0;
  double next_fixed_target_m_ = 0.0;
};

// Where a distance falls between two references.
struct RouteBracket {
  int behind = 0;         // reference at or behind d
  int front = 0;          // reference in front of d (== behind at the route's ends)
  double fraction = 0.0;  // 0 at `behind`, 1 at `front`
};

// The teach run's geometry, built once at route-load time from the
// references' odometry poses. All queries are O(log n) and do not allocate.
// Before the first and beyond the last reference the route is extended with
// constant heading.
class RouteGeometry {
 public:
  // Half width of the central difference behind turnRateAt(): smooths the
  // piecewise-linear teach heading so that the feed-forward has no spikes at
  // reference positions and stays finite where the teacher turned on the spot.
  static constexpr double kDefaultTurnRateHalfWindowM = 0.1;

  RouteGeometry() = default;
  // Throws std::invalid_argument on an empty list, non-finite values or
  // decreasing distances. Prefer create() where the input comes from a file.
  explicit RouteGeometry(std::span<const ReferencePose> references,
                         double turn_rate_half_window_m = kDefaultTurnRateHalfWindowM);
  static Expected<RouteGeometry> create(std::span<const ReferencePose> references,
                                        double turn_rate_half_window_m = kDefaultTurnRateHalfWindowM);

  bool empty() const { return distances_m_.empty(); }
  int referenceCount() const { return static_cast<int>(distances_m_.size()); }
  double referenceDistance(int index) const { return distances_m_[static_cast<std::size_t>(index)]; }
  // Teach heading at a reference, unwrapped along the route.
  double referenceHeading(int index) const { return headings_rad_[static_cast<std::size_t>(index)]; }
  std::span<const double> distances_m() const { return distances_m_; }

  double start_m() const { return distances_m_.empty() ? 0.0 : distances_m_.front(); }
  double end_m() const { return distances_m_.empty() ? 0.0 : distances_m_.back(); }
  double length_m() const { return end_m() - start_m(); }

  // References behind and in front of d. Where several references share a
  // distance (the teacher turned on the spot), `behind` is the last of them.
  RouteBracket bracket(double distance_m) const;
  // Index of the reference nearest to d.
  int nearestReference(double distance_m) const;

  // Teach heading at d, linearly interpolated between references, unwrapped
  // (continuous along the route).
  double headingAt(double distance_m) const;
  // Teach heading change over [d0, d1]: eq. 3's delta-theta_ref.
  double headingChange(double d0_m, double d1_m) const { return headingAt(d1_m) - headingAt(d0_m); }
  // d(theta_teach)/dd at d (rad/m), for the steering feed-forward
  // (docs/algorithms.md §5).
  double turnRateAt(double distance_m) const;
  // True when the teach heading varies by more than threshold_deg (max - min)
  // over [d, d + lookahead_m] (docs/algorithms.md §5, "tight turn").
  bool isTightTurnAhead(double distance_m, double lookahead_m = 0.5, double threshold_deg = 20.0) const;

 private:
  std::vector<double> distances_m_;
  std::vector<double> headings_rad_;  // unwrapped
  double turn_rate_half_window_m_ = kDefaultTurnRateHalfWindowM;
};

}  // namespace vigil::dsp
