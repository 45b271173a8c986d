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
    objects_.push_back({"suitcase", {}, {}, {}, {}, {}, 0});
    is_person_.push_back(false);
  }
  if (person) {
    objects_.push_back({"person", {}, {}, {}, {}, {}, 0});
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
  const auto wrappedDx = [w](double a, double b) {
    double dx = a - b;
    if (dx > 0.5 * w) dx -= w;
    if (dx < -0.5 * w) dx += w;
    return dx;
  };
  const int person = [&] {
    for (std::size_t i = 0; i < objects_.size(); ++i)
      if (is_person_[i]) return static_cast<int>(i);
    return -1;
  }();
  blob_object_.assign(static_cast<std::size_t>(std::max(blobs, 1)), -1);
  // The person's centroid: all its truth pixels (it may be cut in several
  // blobs by what stands in front of it), x averaged across the seam.
  double person_area = 0.0, person_dx = 0.0, person_y = 0.0, person_x0 = -1.0;
  for (int b = 1; b < blobs; ++b) {
    const int area = stats_.at<int>(b, cv::CC_STAT_AREA);
    if (area < params_.min_visible_pixels) continue;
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
    blob_object_[static_cast<std::size_t>(b)] = object;
    if (object >= 0) {
      Object& o = objects_[static_cast<std::size_t>(object)];
      if (!o.first_visible_s) o.first_visible_s = t_s;
      o.last_visible_s = t_s;
    }
    if (object >= 0 && object == person) {
      if (person_x0 < 0.0) person_x0 = cx;
      person_dx += area * wrappedDx(cx, person_x0);
      person_y += area * cy;
      person_area += area;
    }
  }
  FrameRow row;
  row.t_s = t_s;
  row.confirmed = status.track_confirmed;
  row.estimate_x = status.estimate.x_px;
  row.estimate_y = status.estimate.y_px;
  row.weight_share = status.estimate.weight_share;
  if (status.targets > 0 && !std::isnan(status.target_height_m[0]))
    row.estimate_height_m = status.target_height_m[0];
  row.window_pixels = status.estimate.anomaly_pixels;
  row.mask_pixels = status.anomaly_pixels;
  row.mask_on_truth = static_cast<int>(errors.truth_pixels - errors.fn);
  row.person_pixels = static_cast<int>(person_area);
  if (person_area > 0.0) {
    row.person_x = std::fmod(person_x0 + person_dx / person_area + w, static_cast<double>(w));
    row.person_y = person_y / person_area;
    double detected_dx = 0.0, detected_y = 0.0;
    int detected = 0;
    for (int y = 0; y < mask.rows; ++y) {
      const auto* m = mask.ptr<std::uint8_t>(y);
      const auto* l = labels_.ptr<int>(y);
      for (int x = 0; x < mask.cols; ++x) {
        if (m[x] == 0 || l[x] == 0 || blob_object_[static_cast<std::size_t>(l[x])] != person) continue;
        detected_dx += wrappedDx(x, person_x0);
        detected_y += y;
        ++detected;
      }
    }
    if (detected > 0) {
      row.person_detected_pixels = detected;
      row.person_detected_x = std::fmod(person_x0 + detected_dx / detected + w, static_cast<double>(w));
      row.person_detected_y = detected_y / detected;
    }
  }

  // The truth blob nearest to an estimate (§5's tracking error: to its
  // centroid, x wrapped in azimuth), and whether the estimate is on it.
  struct Nearest {
    std::optional<double> error;
    int object = -1;
    bool on_blob = false;
  };
  const auto nearestBlob = [&](const dsp::TrackEstimate& estimate) {
    Nearest n;
    for (int b = 1; b < blobs; ++b) {
      if (stats_.at<int>(b, cv::CC_STAT_AREA) < params_.min_visible_pixels) continue;
      const double dx = wrappedDx(estimate.x_px, centroids_.at<double>(b, 0));
      const double error = std::hypot(dx, estimate.y_px - centroids_.at<double>(b, 1));
      if (!n.error || error < *n.error) {
        n.error = error;
        n.object = blob_object_[static_cast<std::size_t>(b)];
        // "Locked": the estimate on the blob, give or take half a window.
        const cv::Rect box(stats_.at<int>(b, cv::CC_STAT_LEFT) - 12, stats_.at<int>(b, cv::CC_STAT_TOP) - 12,
                           stats_.at<int>(b, cv::CC_STAT_WIDTH) + 25,
                           stats_.at<int>(b, cv::CC_STAT_HEIGHT) + 25);
        n.on_blob = box.contains(cv::Point(static_cast<int>(estimate.x_px), static_cast<int>(estimate.y_px)));
      }
    }
    return n;
  };
  const auto personError = [&](const dsp::TrackEstimate& estimate) {
    return std::hypot(wrappedDx(estimate.x_px, row.person_x), estimate.y_px - row.person_y);
  };

  // The first filter's (the whole mask): the columns of tracking.csv.
  const Nearest first = status.track_confirmed ? nearestBlob(status.estimate) : Nearest{};
  row.nearest_object = first.object;
  if (first.error) row.nearest_error_px = *first.error;
  if (first.error && first.object >= 0 && first.object == person && person_area > 0.0) {
    const double error = personError(status.estimate);
    first_person_error_sum_ += error;
    ++first_person_error_n_;
    row.person_error_px = error;
  }
  if (first.object >= 0 && first.on_blob) {
    Object& o = objects_[static_cast<std::size_t>(first.object)];
    if (!o.first_lock_s && o.first_visible_s) o.first_lock_s = t_s - *o.first_visible_s;
  }
  // The figures: the track on each object, whichever filter holds
  // it (each next filter follows what the ones before it do not). The
  // person's error from the first confirmed filter on the person's blob
  // (give or take half a window, as "locked"); a filter whose nearest truth
  // blob is the person's but far off it follows something else (lab seed 5:
  // 150-210 px off), counted apart. An object is locked once any confirmed
  // filter is on it.
  bool person_scored = false;
  bool person_nearest = false;
  // A status without the filters' list (targets 0) has the first alone.
  const bool listed = status.targets > 0;
  const int targets = listed ? std::min(status.targets, kMaxTrackTargets) : 1;
  for (int k = 0; k < targets; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const bool confirmed = listed ? status.target_confirmed[i] : status.track_confirmed;
    const dsp::TrackEstimate& estimate = listed ? status.target_estimates[i] : status.estimate;
    if (!confirmed) continue;
    const Nearest n = k == 0 ? first : nearestBlob(estimate);
    const bool near_person = n.error && n.object >= 0 && n.object == person && person_area > 0.0;
    person_nearest = person_nearest || near_person;
    if (!person_scored && near_person && n.on_blob) {
      const double error = personError(estimate);
      person_error_sum_ += error;
      ++person_error_n_;
      row.person_track_error_px = error;
      row.person_track = k;
      person_scored = true;
    }
    if (n.object >= 0 && n.on_blob) {
      Object& o = objects_[static_cast<std::size_t>(n.object)];
      if (!o.lock_s && o.first_visible_s) o.lock_s = t_s - *o.first_visible_s;
    }
  }
  if (person_nearest && !person_scored) ++person_off_blob_frames_;
  rows_.push_back(row);
  if (!status.track_confirmed) return;
  if (!first.error) {
    ++confirmed_without_truth_;
    return;
  }
  track_error_sum_ += *first.error;
  ++track_error_n_;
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

std::optional<double> SimAnomalyScorer::meanPersonErrorPx() const {
  if (person_error_n_ == 0) return std::nullopt;
  return person_error_sum_ / person_error_n_;
}

std::optional<double> SimAnomalyScorer::firstFilterPersonErrorPx() const {
  if (first_person_error_n_ == 0) return std::nullopt;
  return first_person_error_sum_ / first_person_error_n_;
}

std::optional<double> SimAnomalyScorer::lockSeconds(std::string_view kind) const {
  for (const Object& o : objects_)
    if (o.kind == kind) return o.lock_s;
  return std::nullopt;
}

std::optional<double> SimAnomalyScorer::firstFilterLockSeconds(std::string_view kind) const {
  for (const Object& o : objects_)
    if (o.kind == kind) return o.first_lock_s;
  return std::nullopt;
}

void SimAnomalyScorer::writeFrameCsv(std::ostream& out) const {
  out << "t_s,confirmed,estimate_x,estimate_y,weight_share,window_pixels,mask_pixels,mask_on_truth,"
         "nearest_object,nearest_error_px,"
         "person_pixels,person_x,person_y,person_error_px,"
         "person_detected_pixels,person_detected_x,person_detected_y,person_track,person_track_error_px,"
         "estimate_height_m\n";
  for (const FrameRow& r : rows_)
    out << r.t_s << ',' << (r.confirmed ? 1 : 0) << ',' << r.estimate_x << ',' << r.estimate_y << ','
        << r.weight_share << ',' << r.window_pixels << ',' << r.mask_pixels << ',' << r.mask_on_truth << ','
        << (r.nearest_object >= 0 ? objects_[static_cast<std::size_t>(r.nearest_object)].kind
                                  : std::string("-"))
        << ',' << r.nearest_error_px << ',' << r.person_pixels << ',' << r.person_x << ',' << r.person_y
        << ',' << r.person_error_px << ',' << r.person_detected_pixels << ',' << r.person_detected_x << ','
        << r.person_detected_y << ',' << r.person_track << ',' << r.person_track_error_px << ','
        << r.estimate_height_m << '\n';
}

nlohmann::json SimAnomalyScorer::anomalyJson(std::string_view method) const {
  nlohmann::json events = nlohmann::json::array();
  for (const Object& o : objects_)
    events.push_back({{"kind", o.kind},
                      {"visible", o.first_visible_s.has_value()},
                      {"detected", o.alarms > 0},
                      {"alarms", o.alarms},
                      {"latency_s", optionalJson(o.alarm_s)},
                      {"lock_s", optionalJson(o.lock_s)},
                      {"first_filter_lock_s", optionalJson(o.first_lock_s)}});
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
  // mean_error_px is the figure (the walking person's centroid,
  // from the filter on it); first_filter_* the first filter's alone, and
  // mean_error_all_objects_px its nearest blob of any object, as before.
  return {{"mean_error_px", optionalJson(meanPersonErrorPx())},
          {"frames_on_person", person_error_n_},
          {"frames_near_person_off_its_blob", person_off_blob_frames_},
          {"first_filter_mean_error_px", optionalJson(firstFilterPersonErrorPx())},
          {"first_filter_frames_on_person", first_person_error_n_},
          {"mean_error_all_objects_px", optionalJson(meanTrackingErrorPx())},
          {"frames_confirmed_on_truth", track_error_n_},
          {"frames_confirmed_without_truth", confirmed_without_truth_}};
}

}  // namespace vigil::app
