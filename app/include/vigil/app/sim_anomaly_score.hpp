#pragma once
// Scores the firmware's anomaly task in a simulated patrol against the
// renderer's ground truth: pixel errors (paper §6), tracking error and lock
// time (§5), and which alarms belong to which scenario object (a suitcase, a
// person) — the `anomaly` and `tracking` blocks of metrics.json
// (docs/datasets.md "Simulated run").
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "vigil/app/alarm.hpp"
#include "vigil/app/firmware.hpp"
#include "vigil/drivers/sim/pose.hpp"
#include "vigil/drivers/sim/world.hpp"
#include "vigil/dsp/panorama.hpp"

namespace vigil::app {

struct AnomalyScoreParams {
  // A truth blob smaller than this is not yet "visible" (the track gate's
  // minimum: an object of fewer pixels cannot be confirmed).
  int min_visible_pixels = 30;
  // An alarm belongs to the visible object nearest in azimuth within this.
  double attribute_azimuth_deg = 25.0;
  // An object counts as visible for an alarm if seen within this time.
  double recently_visible_s = 1.0;
};

// The dataset truth (docs/datasets.md: 255 anomalous, 0 normal, 128 ignore)
// from the renderer's object mask: a one-pixel band around every object is
// "ignore" (its pixels are mixed: the panorama samples them half object, half
// background), and so is every object blob smaller than min_pixels (too far
// away to be seen by any method or confirmed by the track gate).
void datasetTruth(const cv::Mat& object_mask, int min_pixels, cv::Mat& truth);

class SimAnomalyScorer {
 public:
  SimAnomalyScorer(const drivers::sim::World& world, bool suitcase, bool person, dsp::PanoramaSpec spec,
                   AnomalyScoreParams params = {});

  // One frame the anomaly task processed: its mask and status, the truth
  // (datasetTruth of the renderer's mask at the frame's capture pose and
  // time).
  void addFrame(double t_s, const drivers::sim::Pose2D& pose, const cv::Mat& mask, const cv::Mat& truth,
                const AnomalyStatus& status);
  // An alarm event, with the true pose at its frame.
  void addAlarm(const AlarmEvent& alarm, double t_s, const drivers::sim::Pose2D& pose);

  nlohmann::json anomalyJson(std::string_view method) const;
  nlohmann::json trackingJson() const;

  // For tests: alarms per object kind, and those attributed to none.
  int alarmsFor(std::string_view kind) const;
  int falseAlarms() const { return false_alarms_; }
  // The tracking figure: the confirmed estimate against the centroid
  // of the walking person's truth pixels, over the frames where a filter is
  // on the person's blob (give or take half a window; the first such
  // filter's estimate; null without a person or such a frame). Each next
  // filter follows what the ones before it do not, so the person's track
  // may be any of them.
  std::optional<double> meanPersonErrorPx() const;
  // Frames where a confirmed filter's nearest truth blob was the person's
  // but none was on it (following something else near it).
  int personOffBlobFrames() const { return person_off_blob_frames_; }
  // The earlier figure, the first filter alone (the whole mask), over the
  // frames whose nearest truth blob is the person's wherever the estimate.
  std::optional<double> firstFilterPersonErrorPx() const;
  // The earlier figure: the first filter against the nearest truth blob of
  // any object (the suitcase too), over every confirmed frame with truth.
  std::optional<double> meanTrackingErrorPx() const;
  // From an object's first visibility to the first frame a confirmed
  // filter's estimate is on it (any filter / the first one).
  std::optional<double> lockSeconds(std::string_view kind) const;
  std::optional<double> firstFilterLockSeconds(std::string_view kind) const;

  // One row per scored frame (tracking.csv of `vigil sim`): for looking at
  // where the estimate was against the truth.
  struct FrameRow {
    double t_s = 0.0;
    bool confirmed = false;
    float estimate_x = 0.0f, estimate_y = 0.0f, weight_share = 0.0f;
    int window_pixels = 0;
    int mask_pixels = 0, mask_on_truth = 0;  // the whole mask; its pixels on objects (true positives)
    int nearest_object = -1;                 // index into the objects, -1: none
    double nearest_error_px = -1.0;
    int person_pixels = 0;  // truth pixels attributed to the person
    double person_x = -1.0, person_y = -1.0;
    // The mask's pixels on the person and their centroid (-1 without any):
    // what a tracker could at best estimate from this frame's detection.
    int person_detected_pixels = 0;
    double person_detected_x = -1.0, person_detected_y = -1.0;
    double person_error_px = -1.0;    // the first filter's; -1 where not counted
    double estimate_height_m = -1.0;  // the first filter's object's height (-1 unknown)
    int person_track = -1;            // the filter scored on the person, -1 none
    double person_track_error_px = -1.0;
  };
  const std::vector<FrameRow>& frameRows() const { return rows_; }
  void writeFrameCsv(std::ostream& out) const;

 private:
  struct Object {
    std::string kind;
    std::optional<double> first_visible_s;
    std::optional<double> last_visible_s;
    std::optional<double> lock_s;        // first confirmed track on it, from first visibility
    std::optional<double> first_lock_s;  // the same, the first filter's
    std::optional<double> alarm_s;       // first alarm attributed, from first visibility
    int alarms = 0;
  };
  double objectAzimuthDeg(std::size_t i, double t_s, const drivers::sim::Pose2D& pose) const;

  const drivers::sim::World& world_;
  dsp::PanoramaSpec spec_;
  AnomalyScoreParams params_;
  std::vector<Object> objects_;
  std::vector<bool> is_person_;
  double fp_norm_sum_ = 0.0, fn_norm_sum_ = 0.0;
  int scored_ = 0;              // frames with truth pixels
  int empty_frames_ = 0;        // frames without
  int false_alarm_frames_ = 0;  // ... that got mask pixels
  double track_error_sum_ = 0.0;
  int track_error_n_ = 0;
  double person_error_sum_ = 0.0;  // the filter on the person
  int person_error_n_ = 0;
  double first_person_error_sum_ = 0.0;
  int first_person_error_n_ = 0;
  int person_off_blob_frames_ = 0;
  int confirmed_without_truth_ = 0;
  int false_alarms_ = 0;
  cv::Mat anomalous_, labels_, stats_, centroids_;
  std::vector<int> blob_object_;  // per truth blob this frame: object index, -1 none
  std::vector<FrameRow> rows_;
};

}  // namespace vigil::app
