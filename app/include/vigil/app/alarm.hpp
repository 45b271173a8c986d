#pragma once
// Track -> alarm (docs/algorithms.md §7; docs/architecture.md "anomaly"):
// a track that the gate confirms raises an alarm event, once per object.
//
// "The same object" (decided): the particle filter follows one blob and
// re-finds it after a loss near where it was; the robot meanwhile moves along
// the route, so the bearing of a still object swings as it is passed, and a
// walker is lost behind furniture and found again metres away. Objects are
// therefore remembered where they are in the world: the blob's lowest pixel
// is taken as its foot on the floor, which with the camera's height gives a
// range (paper Fig. 1: the mirror looks down on the floor around the robot),
// and with the robot's odometry pose a position in the pass's odometry frame.
//
// A new confirmed track is a candidate first: it must be followed for
// alarm_after_s before it can alarm (a patch of floor that parallax makes
// differ for a few frames is not an intruder), and over that time it shows
// whether it moves. Then:
//   - its foot slower than moving_speed_mps: it is still; faster even
//     when along the line of sight only what exceeds the range error
//     (range_error_fraction of the range) counts: it walks; in between it
//     is unsure (a suitcase whose blob is still being segmented as the
//     robot approaches has a foot that jumps towards the robot, and so does
//     a walker coming straight at it: corridor seed 2, lab seed 1);
//   - a still or unsure candidate is a remembered still or unsure object
//     when it lies within same_place_m (+ range_error_fraction of its
//     range) of it;
//   - a walking or unsure candidate is a remembered walking or unsure
//     object when that, at walking_speed_mps since it was last seen, could
//     have got there (a still one too, within 2 s: a walker that stops);
//   - otherwise it is new: remembered, and it alarms.
// Followed on after that, an object whose foot is seen to walk (the same
// test over the longer time) is a walker from then on.
// The blob's top, with the foot's range, gives its height: one at least
// person_min_height_m tall is a person, one shorter does not walk (what its
// foot does is its segmentation: unsure at most), and two sightings of a
// person may be one walker that stopped however long ago (within a walk).
// A track that jumps more than max_step_deg per frame while confirmed, or
// whose foot moves more than the range error and a walk allow, has moved to
// another blob and is judged afresh; a foot suddenly much farther is hidden
// behind something (the range it had is kept), and one at or above the
// horizon places nothing: such a sighting is matched to an object along its
// bearing, and the object keeps its place. The memory is cleared at the
// start of each pass, so that a suitcase still there on the next lap is
// reported again. Without a pose (a firmware without odometry) the older
// bearing rule applies: same object when within same_object_azimuth_deg and
// same_object_route_m of route, or seen within same_object_gap_s.
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <string_view>

#include <opencv2/core.hpp>

#include "vigil/dsp/panorama.hpp"
#include "vigil/dsp/particle_tracker.hpp"

namespace vigil::app {

// Most objects followed at once (AnomalyTaskParams::targets): each has its
// own filter and gate, and AlarmLogic its own following state for it.
inline constexpr int kMaxTrackTargets = 4;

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

  // World positions (see the header comment). Measured in the simulated
  // office, lab and corridor (docs/anomaly.md "In the closed loop").
  double camera_height_m = 1.30;  // mirror above the floor (paper §2: 130 cm)
  double max_range_m = 12.0;      // a foot nearer the horizon than this is placed here
  double same_place_m = 1.0;
  // One panorama row is ~3 % of the range at 5 m, but the blob's lowest row
  // jumps by several as its segmentation changes: lab seed 4's suitcase, 5 m
  // to the side, from 4.87 m to 6.30 m (29 %) within its half second as a
  // candidate, so 0.2 judged it a walker and it alarmed again when seen
  // still. Measured with 0.3 (before the robust seeds where the references
  // agree): the other 17 patrols of seeds 1-6 alarm as with 0.2; of the 30
  // anomaly-free ones (seeds 1-10, each world) only lab seed 5 alarms, on a
  // bookshelf's foot, as with 0.2. (Since those seeds lab seed 4's suitcase
  // foot also moves 0.13 m across the view: its height tells it does not
  // walk, person_min_height_m.)
  double range_error_fraction = 0.3;
  double walking_speed_mps = 1.5;
  // A candidate whose foot moved faster than this on average is a walker:
  // the person walks at ~1.1 m/s, a still object's foot wanders by the range
  // error as the robot passes it.
  // Measured: still objects 0.00-0.05 m/s (suitcase, floor patches), the
  // walker 0.26-0.39 m/s where it turns or walks towards the robot, 0.6-2 m/s
  // otherwise.
  double moving_speed_mps = 0.25;
  double alarm_after_s = 0.5;
  // A candidate whose foot moved faster than this is not one object (the
  // foot row jumped between blobs, or the blob does not reach the floor): it
  // is followed afresh rather than alarmed.
  double implausible_speed_mps = 3.0;
  // No alarm before the robot has gone this far along the route in a pass:
  // a patrol may start up to ~30 cm off the taught start, and until the
  // steering law has brought the robot onto the path surfaces near it are
  // seen with more parallax than the detectors' disparity range covers
  // (office seed 5: the foot of a cabinet 1.5 m away, at 0.47 m along the
  // route). Measured in the lab (trajectory.csv): a start 27 cm off is still
  // 17 / 13 / 10 cm off at 1 / 1.5 / 2 m, and with the robust method's seeds
  // where the references agree, lab seeds 5 and 6 without anomalies alarmed
  // on a bookshelf's edge 1 m to the right at 1.29 and 1.73 m (none at 2).
  double settle_m = 2.0;
  // A blob whose top stands at least this high above its foot's place on
  // the floor is a person (see the header comment). Measured over the first
  // filter's sightings on each object (vigil sim --anomalies all: office and
  // corridor seed 1, lab seed 4; scripts/object_heights.py): the walker
  // 1.65-1.71 m at the 5th percentile, median 1.76 m; the suitcase median
  // 0.40-0.80 m, at most 0.92 m but for one of the lab's 7 (1.73 m). The
  // camera is at 1.30 m: a person's top is above the horizon at any range, a
  // suitcase's below it. A candidate's stature is what most of its sightings
  // show.
  double person_min_height_m = 1.2;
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
  // Where the estimate is in the world (the pass's odometry frame), when the
  // firmware knows its pose; see footRange().
  bool has_position = false;
  double x_m = 0.0;
  double y_m = 0.0;
  double range_m = 0.0;
  double bearing_rad = 0.0;  // from the robot to it, in that frame
  // How high the blob's top stands above its foot's place (objectHeight());
  // NaN when not known (no position, or the foot at the range cap).
  double height_m = std::numeric_limits<double>::quiet_NaN();
};

// Range along the floor to a foot seen at `foot_elevation_deg` (below the
// horizon: negative) by a camera camera_height_m above the floor, capped at
// max_range_m (also for a foot at or above the horizon).
double footRange(double foot_elevation_deg, const AlarmParams& params);

// The row (fractional, pixel centre) of the lowest anomaly pixel of the blob
// under the estimate: down from the estimate within its `window` columns
// (azimuth wraps) while the blob goes on. The estimate's own row when the
// window holds no anomaly pixel at or below it.
float footRow(const cv::Mat& mask, const dsp::TrackEstimate& estimate, int window);

// The row (fractional, pixel edge) of the highest anomaly pixel of the blob
// under the estimate: up from the estimate within its `window` columns while
// the blob goes on (gaps of up to 4 rows: the opening cuts a walker at the
// neck and the waist). The estimate's own row when the window holds no
// anomaly pixel at or above it.
float topRow(const cv::Mat& mask, const dsp::TrackEstimate& estimate, int window);

// Height above the floor of a blob's top seen at `top_elevation_deg`, the
// blob standing at `range_m` (its foot's footRange()); NaN when the range is
// at the cap (max_range_m: the foot placed nothing).
double objectHeight(double top_elevation_deg, double range_m, const AlarmParams& params);

// Clears the columns of the blob under the estimate, for the next target's
// filter: the estimate's `window` columns and, on either side, each next
// column that holds an anomaly pixel (azimuth wraps), at most max_columns in
// all. Whole columns: a walker's head, body and legs are one object however
// the opening cuts them. Allocates nothing.
void clearBlobColumns(cv::Mat& mask, const dsp::TrackEstimate& estimate, int window, int max_columns);

class AlarmLogic {
 public:
  AlarmLogic(AlarmParams params, dsp::PanoramaSpec panorama, std::string_view method);

  // An alarm when a confirmed track is an object not alarmed before in this
  // pass. `target` is which filter's track it is (0 .. kMaxTrackTargets-1):
  // each is followed on its own, the objects are remembered for all of
  // them, so two filters on one object alarm once. Allocates nothing.
  std::optional<AlarmEvent> update(const TrackObservation& observation, int target = 0);
  // Start of a pass: every object may alarm again.
  void newPass();

  int objectsRemembered() const { return static_cast<int>(count_); }
  std::uint32_t alarmsRaised() const { return next_id_ - 1; }

 private:
  enum class Motion : std::uint8_t { kStill, kUnsure, kWalking };
  // Taller than person_min_height_m or not; unknown without a placed foot.
  enum class Stature : std::uint8_t { kUnknown, kShort, kTall };
  // The stature most of a stretch of sightings showed.
  struct StatureVotes {
    int tall = 0;
    int short_ = 0;
    void add(Stature s);
    Stature verdict() const;
  };
  // What is known of one object from two judgements of it: a person once
  // seen tall stays one (a walker's blob is cut short behind furniture).
  static Stature merged(Stature a, Stature b);
  struct Remembered {
    double route_m = 0.0;
    double azimuth_deg = 0.0;
    std::int64_t stamp_ns = 0;  // last seen
    bool has_position = false;
    bool grounded = true;  // its foot placed it on the floor (see sighting())
    Motion motion = Motion::kStill;
    Stature stature = Stature::kUnknown;  // of a sighting: its candidate's verdict so far
    double x_m = 0.0;                     // last seen here
    double y_m = 0.0;
    double range_m = 0.0;
    double bearing_rad = 0.0;
  };
  // Where and when a track was first seen in one stretch of following.
  struct TrackStart {
    std::int64_t ns = 0;
    double x_m = 0.0;
    double y_m = 0.0;
    double range_m = 0.0;
  };
  // A track followed for less than alarm_after_s.
  struct Candidate {
    bool active = false;
    TrackStart first;
    Remembered last;
    StatureVotes stature;
  };
  // The foot's average speed from `from` to `seen`, counting along the line
  // of sight only what exceeds the range error (range_error_fraction): the
  // foot row of a blob still being segmented jumps, and that moves a still
  // object towards or away from the robot, never across its view.
  double apparentSpeedMps(const TrackStart& from, const Remembered& seen) const;
  static double footSpeedMps(const TrackStart& from, const Remembered& seen);  // plain average speed
  // How the foot moved from `from` to `seen`; shorter than a person (seen's
  // stature), at most unsure.
  Motion motionOf(const TrackStart& from, const Remembered& seen) const;
  static constexpr std::size_t kMaxObjects = 64;

  Remembered sighting(const TrackObservation& obs, double azimuth_deg) const;
  std::optional<std::size_t> findNearByBearing(double route_m, double azimuth_deg,
                                               std::int64_t stamp_ns) const;
  // What one filter's track is doing.
  struct Follower {
    std::optional<std::size_t> following;  // the object the confirmed track is
    TrackStart following_since;            // where following it began
    StatureVotes following_stature;        // since then
    Candidate candidate;
  };
  std::optional<std::size_t> findNear(const Remembered& seen, Motion motion, const Follower& asking) const;
  bool followedByAnother(std::size_t object, const Follower& asking) const;
  // A followed object's foot seen suddenly farther than the range error and
  // a walk allow is hidden, not gone away: a walker's legs behind a desk or a
  // partition leave the blob's lowest pixel above the floor, which places it
  // metres too far (office seed 2: from 4.5 m to 11.1 m in one frame, and
  // found again 6.8 m from that the walker alarmed twice). It keeps the
  // range it had, in its new direction.
  Remembered withHeldRange(const Remembered& before, Remembered seen) const;
  // A followed object seen, from one frame to the next, farther from where
  // it was than the range error, a walk and kSameSpotM allow: the filter
  // slid onto another blob within max_step_deg (lab seed 1: from the walker
  // onto the suitcase 2.5 m nearer, and the walker's memory went with it).
  bool jumped(const Remembered& before, const Remembered& seen) const;
  // Where the robot was when it saw `seen`: its foot less its range along
  // its bearing.
  struct RobotPosition {
    double x_m = 0.0;
    double y_m = 0.0;
  };
  static RobotPosition robotAt(const Remembered& seen);
  // A sighting not grounded of a placed object: it keeps its place, seen in
  // a new direction and time.
  static void seenInPlace(Remembered& o, const Remembered& seen);
  // How far o is from the ray along seen's bearing (a sighting not grounded).
  static double fromBearing(const Remembered& o, const Remembered& seen);
  // A sighting of a person's height is not an object remembered shorter than
  // a person: someone behind it or passing it (slackTo(), update()).
  static bool tallSightingOfShortObject(const Remembered& o, const Remembered& seen);
  // How much nearer `seen` is to `o` than the most it may be from it to be
  // it (same_place_m, the range error, a walker's walk since); none when it
  // cannot be it (too far, or one still and the other walking).
  std::optional<double> slackTo(const Remembered& o, const Remembered& seen, Motion motion) const;
  // Another filter's candidate just now fits `object` better than this
  // sighting does with `slack`.
  bool claimedByAnotherCandidate(std::size_t object, const Remembered& seen, double slack,
                                 const Follower& asking) const;
  // The remembered object (other than `except`) nearest to p within
  // kSameSpotM, if any: p is on its very spot.
  std::optional<std::size_t> onTheSpotOf(const Remembered& p, std::optional<std::size_t> except = {}) const;
  // "Just now" for another filter's sighting: two anomaly frames at 15 Hz.
  static constexpr std::int64_t kJustNowNs = 150'000'000;
  // Within this of a remembered object, a sighting is it, whatever the motion.
  static constexpr double kSameSpotM = 0.3;
  // Remembers a new object, followed by `follower` from now on.
  AlarmEvent remember(const Remembered& seen, Motion motion, const TrackObservation& obs, Follower& follower);

  AlarmParams params_;
  dsp::PanoramaSpec panorama_;
  std::array<char, 16> method_{};
  std::array<Remembered, kMaxObjects> objects_{};
  std::size_t count_ = 0;
  std::size_t oldest_ = 0;  // overwritten first when the memory is full
  std::array<Follower, kMaxTrackTargets> followers_{};
  std::optional<double> pass_start_m_;  // route position of the pass's first observation
  std::uint32_t next_id_ = 1;
};

// Azimuth difference a - b folded into (-180, 180].
double azimuthDifferenceDeg(double a_deg, double b_deg);

}  // namespace vigil::app
