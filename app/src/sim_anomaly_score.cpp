#include "vigil/app/sim_anomaly_score.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <opencv2/imgproc.hpp>

#include "vigil/app/anomaly_eval.hpp"

namespace vigil::app {

namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

nlohmann::json optionalJson(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

}  // namespace

void datasetTruth(const cv::Mat& object_mask, int min_pixels, cv::Mat& truth) {
  CV_Assert(object_mask.type() == CV_8UC1);
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(object_mask, labels, stats, centroids, 8, CV_32S);
  truth.create(object_mask.size(), CV_8UC1);
  for (int y = 0; y < object_mask.rows; ++y) {
    const auto* l = labels.ptr<int>(y);
    auto* t = truth.ptr<std::uint8_t>(y);
    for (int x = 0; x < object_mask.cols; ++x) {
      const int label = l[x];
      t[x] = label == 0 ? 0 : (stats.at<int>(label, cv::CC_STAT_AREA) >= min_pixels ? 255 : 128);
    }
  }
  (void)n;
  cv::Mat grown;
  cv::dilate(object_mask, grown, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  truth.setTo(128, grown & ~object_mask);
}

SimAnomalyScorer::SimAnomalyScorer(const drivers::sim::World& world, bool suitcase, bool person,
                                   dsp::PanoramaSpec spec, AnomalyScoreParams params)
    : world_(world), spec_(spec), params_(params) {
  if (suitcase) {
    objects_.push_back({"suitcase", {}, {}, {}, {}, 0});
    is_person_.push_back(false);
  }
  if (person) {
    objects_.push_back({"person", {}, {}, {}, {}, 0});
    is_person_.push_back(true);
  }
}

double SimAnomalyScorer::objectAzimuthDeg(std::size_t i, double t_s, const drivers::sim::Pose2D& pose) const {
  const drivers::sim::Point2 p =
      is_person_[i] ? drivers::sim::personPosition(world_.person, t_s) : world_.suitcase.centre;
  // docs/algorithms.md "Coordinates": azimuth to the robot's left of ahead.
  const double az = (std::atan2(p.y_m - pose.y_m, p.x_m - pose.x_m) - pose.heading_rad) * kRadToDeg;
  return std::fmod(std::fmod(az, 360.0) + 360.0, 360.0);
}

void SimAnomalyScorer::addFrame(double t_s, const drivers::sim::Pose2D& pose, const cv::Mat& mask,
                                const cv::Mat& truth, const AnomalyStatus& status) {
  // Pixel errors (paper §6): normalised by the truth's anomalous pixels.
  // The same counting as `vigil eval` (128 = ignore).
  const PixelErrors errors = countErrors(mask, truth);
  const long long truth_px = errors.truth_pixels, fp = errors.fp, fn = errors.fn;
  if (truth_px > 0) {
    fp_norm_sum_ += static_cast<double>(fp) / static_cast<double>(truth_px);
    fn_norm_sum_ += static_cast<double>(fn) / static_cast<double>(truth_px);
    ++scored_;
  } else {
    ++empty_frames_;
    if (fp > 0) ++false_alarm_frames_;
  }

  // Truth blobs, each attributed to the object nearest in azimuth.
  cv::compare(truth, 128, anomalous_, cv::CMP_GT);
  const int blobs = cv::connectedComponentsWithStats(anomalous_, labels_, stats_, centroids_, 8, CV_32S);
  const float w = static_cast<float>(truth.cols);
  std::optional<double> best_error;
  int best_object = -1;
  bool estimate_on_blob = false;
  for (int b = 1; b < blobs; ++b) {
    if (stats_.at<int>(b, cv::CC_STAT_AREA) < params_.min_visible_pixels) continue;
    const double cx = centroids_.at<double>(b, 0);
    const double cy = centroids_.at<double>(b, 1);
    int object = -1;
    double nearest = params_.attribute_azimuth_deg;
    for (std::size_t i = 0; i < objects_.size(); ++i) {
      const double d = std::abs(azimuthDifferenceDeg(spec_.azimuthDeg(cx), objectAzimuthDeg(i, t_s, pose)));
      if (d <= nearest) {
        nearest = d;
        object = static_cast<int>(i);
      }
    }
    if (object >= 0) {
      Object& o = objects_[static_cast<std::size_t>(object)];
      if (!o.first_visible_s) o.first_visible_s = t_s;
      o.last_visible_s = t_s;
    }
    if (!status.track_confirmed) continue;
    // Tracking error (§5): the estimate against the nearest blob's centroid,
    // x wrapped in azimuth.
    float dx = std::abs(status.estimate.x_px - static_cast<float>(cx));
    dx = std::min(dx, w - dx);
    const double error = std::hypot(dx, status.estimate.y_px - cy);
    if (!best_error || error < *best_error) {
      best_error = error;
      best_object = object;
      // "Locked": the estimate on the blob, give or take half a window.
      const cv::Rect box(stats_.at<int>(b, cv::CC_STAT_LEFT) - 12, stats_.at<int>(b, cv::CC_STAT_TOP) - 12,
                         stats_.at<int>(b, cv::CC_STAT_WIDTH) + 25,
                         stats_.at<int>(b, cv::CC_STAT_HEIGHT) + 25);
      estimate_on_blob = box.contains(
          cv::Point(static_cast<int>(status.estimate.x_px), static_cast<int>(status.estimate.y_px)));
    }
  }
  if (!status.track_confirmed) return;
  if (!best_error) {
    ++confirmed_without_truth_;
    return;
  }
  track_error_sum_ += *best_error;
  ++track_error_n_;
  if (best_object >= 0 && estimate_on_blob) {
    Object& o = objects_[static_cast<std::size_t>(best_object)];
    if (!o.lock_s && o.first_visible_s) o.lock_s = t_s - *o.first_visible_s;
  }
}

void SimAnomalyScorer::addAlarm(const AlarmEvent& alarm, double t_s, const drivers::sim::Pose2D& pose) {
  int object = -1;
  double nearest = params_.attribute_azimuth_deg;
  for (std::size_t i = 0; i < objects_.size(); ++i) {
    const Object& o = objects_[i];
    if (!o.last_visible_s || t_s - *o.last_visible_s > params_.recently_visible_s) continue;
    const double d = std::abs(azimuthDifferenceDeg(alarm.azimuth_deg, objectAzimuthDeg(i, t_s, pose)));
    if (d <= nearest) {
      nearest = d;
      object = static_cast<int>(i);
    }
  }
  if (object < 0) {
    ++false_alarms_;
    return;
  }
  Object& o = objects_[static_cast<std::size_t>(object)];
  ++o.alarms;
  if (!o.alarm_s && o.first_visible_s) o.alarm_s = t_s - *o.first_visible_s;
}

int SimAnomalyScorer::alarmsFor(std::string_view kind) const {
  for (const Object& o : objects_)
    if (o.kind == kind) return o.alarms;
  return 0;
}

std::optional<double> SimAnomalyScorer::meanTrackingErrorPx() const {
  if (track_error_n_ == 0) return std::nullopt;
  return track_error_sum_ / track_error_n_;
}

nlohmann::json SimAnomalyScorer::anomalyJson(std::string_view method) const {
  nlohmann::json events = nlohmann::json::array();
  for (const Object& o : objects_)
    events.push_back({{"kind", o.kind},
                      {"visible", o.first_visible_s.has_value()},
                      {"detected", o.alarms > 0},
                      {"alarms", o.alarms},
                      {"latency_s", optionalJson(o.alarm_s)},
                      {"lock_s", optionalJson(o.lock_s)}});
  return {{"method", method},
          {"frames_scored", scored_},
          {"fp_norm_mean", scored_ > 0 ? nlohmann::json(fp_norm_sum_ / scored_) : nlohmann::json(nullptr)},
          {"fn_norm_mean", scored_ > 0 ? nlohmann::json(fn_norm_sum_ / scored_) : nlohmann::json(nullptr)},
          {"anomaly_free_frames", empty_frames_},
          {"false_alarm_frames", false_alarm_frames_},
          {"events", events},
          {"false_alarms", false_alarms_}};
}

nlohmann::json SimAnomalyScorer::trackingJson() const {
  return {{"mean_error_px", optionalJson(meanTrackingErrorPx())},
          {"frames_confirmed_on_truth", track_error_n_},
          {"frames_confirmed_without_truth", confirmed_without_truth_}};
}

}  // namespace vigil::app
