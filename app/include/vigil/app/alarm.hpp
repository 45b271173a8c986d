#pragma once
// Track -> alarm (docs/algorithms.md §7; docs/architecture.md "anomaly"):
// a track that the gate confirms raises an alarm event, once per object.
//
// "The same object" (decided): the particle filter follows one blob and
// re-finds it after a short loss near where it was; the robot meanwhile moves
// along the route. An object is remembered by where it was last seen: route
// position and azimuth. A newly confirmed track within same_object_route_m of
// route and same_object_azimuth_deg of azimuth of a remembered object is that
// object again (no second alarm); so is a track that jumps less than
// max_step_deg per frame while it stays confirmed. A jump further than that
// while confirmed is a different blob (the filter moved to another object)
// and is judged afresh. The memory is cleared at the start of each pass, so
// that a suitcase still there on the next lap is reported again.
#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

#include "vigil/dsp/panorama.hpp"
#include "vigil/dsp/particle_tracker.hpp"

namespace vigil::app {

struct AlarmParams {
  double same_object_azimuth_deg = 30.0;
  double same_object_route_m = 3.0;
  // ... or within same_object_azimuth_deg and seen less than this long ago,
  // wherever the robot is now: a person walking beside the robot's path is
  // lost behind a desk and found again metres further on (measured in the
  // office world: 27 s and 6.4 m between two sightings of the walker).
  double same_object_gap_s = 30.0;
  // Largest azimuth change per anomaly frame of one followed object. A
  // person 1.5 m away walking 1.5 m/s across the view moves ~4 deg per frame
  // at 15 Hz; passing a suitcase 0.7 m beside the route at 0.5 m/s, ~3 deg.
  double max_step_deg = 15.0;
};

// One alarm (plain data, for the event log, the snapshot and telemetry).
struct AlarmEvent {
  std::uint32_t id = 0;  // 1, 2, ... within the run
  std::int64_t stamp_ns = 0;
  std::uint64_t frame_sequence = 0;
  double route_distance_m = 0.0;
  double azimuth_deg = 0.0;    // to the robot's left of straight ahead, [0, 360)
  double elevation_deg = 0.0;  // above the horizon
  float x_px = 0.0f;           // the track estimate in the anomaly panorama
  float y_px = 0.0f;
  float weight_share = 0.0f;
  int anomaly_pixels = 0;
  std::array<char, 16> method{};  // detector name, NUL-terminated
  std::string_view methodName() const;
};
static_assert(std::is_trivially_copyable_v<AlarmEvent>);

// What the anomaly task hands the alarm logic each frame.
struct TrackObservation {
  std::int64_t stamp_ns = 0;
  std::uint64_t frame_sequence = 0;
  double route_distance_m = 0.0;
  dsp::TrackEstimate estimate;
  bool confirmed = false;  // the track gate's state after this frame
  // This frame's estimate passes the gate's test by itself. A confirmed
  // track keeps its state through a few failing frames (hysteresis); their
  // estimates are noise and neither move nor raise anything.
  bool passing = false;
};

class AlarmLogic {
 public:
  AlarmLogic(AlarmParams params, dsp::PanoramaSpec panorama, std::string_view method);

  // An alarm when a confirmed track is an object not alarmed before in this
  // pass. Allocates nothing.
  std::optional<AlarmEvent> update(const TrackObservation& observation);
  // Start of a pass: every object may alarm again.
  void newPass();

  int objectsRemembered() const { return static_cast<int>(count_); }
  std::uint32_t alarmsRaised() const { return next_id_ - 1; }

 private:
  struct Remembered {
    double route_m = 0.0;
    double azimuth_deg = 0.0;
    std::int64_t stamp_ns = 0;  // last seen
  };
  static constexpr std::size_t kMaxObjects = 64;

  std::optional<std::size_t> findNear(double route_m, double azimuth_deg, std::int64_t stamp_ns) const;

  AlarmParams params_;
  dsp::PanoramaSpec panorama_;
  std::array<char, 16> method_{};
  std::array<Remembered, kMaxObjects> objects_{};
  std::size_t count_ = 0;
  std::size_t oldest_ = 0;                // overwritten first when the memory is full
  std::optional<std::size_t> following_;  // the object the confirmed track is
  std::uint32_t next_id_ = 1;
};

// Azimuth difference a - b folded into (-180, 180].
double azimuthDifferenceDeg(double a_deg, double b_deg);

}  // namespace vigil::app
