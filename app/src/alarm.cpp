#include "vigil/app/alarm.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace vigil::app {

std::string_view AlarmEvent::methodName() const {
  return {method.data(), ::strnlen(method.data(), method.size())};
}

double azimuthDifferenceDeg(double a_deg, double b_deg) {
  double d = std::fmod(a_deg - b_deg, 360.0);
  if (d <= -180.0) d += 360.0;
  if (d > 180.0) d -= 360.0;
  return d;
}

AlarmLogic::AlarmLogic(AlarmParams params, dsp::PanoramaSpec panorama, std::string_view method)
    : params_(params), panorama_(panorama) {
  const std::size_t n = std::min(method.size(), method_.size() - 1);
  std::memcpy(method_.data(), method.data(), n);
}

double footRange(double foot_elevation_deg, const AlarmParams& params) {
  constexpr double kPi = 3.14159265358979323846;
  const double below = -foot_elevation_deg * kPi / 180.0;
  if (below <= 0.0) return params.max_range_m;
  return std::min(params.camera_height_m / std::tan(below), params.max_range_m);
}

namespace {

// Seconds from one sighting's stamp to a later one's (0 if not later).
double secondsBetween(std::int64_t from_ns, std::int64_t to_ns) {
  return std::max(0.0, static_cast<double>(to_ns - from_ns) / 1e9);
}

// The last row of the blob under the estimate going from the estimate's row
// by `step` (+1 down, -1 up) within its `window` columns (azimuth wraps),
// across gaps of up to max_gap_rows; -1 when there is none.
int blobEndRow(const cv::Mat& mask, const dsp::TrackEstimate& estimate, int window, int step,
               int max_gap_rows) {
  CV_Assert(mask.type() == CV_8UC1 && !mask.empty());
  const int w = mask.cols;
  const int x0 = static_cast<int>(std::lround(estimate.x_px)) - window / 2;
  auto rowHas = [&](int row) {
    const std::uint8_t* p = mask.ptr<std::uint8_t>(row);
    for (int i = 0; i < window; ++i)
      if (p[((x0 + i) % w + w) % w] != 0) return true;
    return false;
  };
  int end = -1;
  int gap = 0;
  for (int row = std::clamp(static_cast<int>(estimate.y_px), 0, mask.rows - 1); row >= 0 && row < mask.rows;
       row += step) {
    if (rowHas(row)) {
      end = row;
      gap = 0;
    } else if (end >= 0 && ++gap > max_gap_rows) {
      break;
    }
  }
  return end;
}

}  // namespace

float footRow(const cv::Mat& mask, const dsp::TrackEstimate& estimate, int window) {
  // The opening leaves holes of up to 2 rows in a foot.
  const int foot = blobEndRow(mask, estimate, window, +1, 2);
  return foot < 0 ? estimate.y_px : static_cast<float>(foot) + 0.5f;
}

float topRow(const cv::Mat& mask, const dsp::TrackEstimate& estimate, int window) {
  const int top = blobEndRow(mask, estimate, window, -1, 4);
  return top < 0 ? estimate.y_px : static_cast<float>(top) - 0.5f;
}

double objectHeight(double top_elevation_deg, double range_m, const AlarmParams& params) {
  if (!(range_m < params.max_range_m)) return std::numeric_limits<double>::quiet_NaN();
  constexpr double kPi = 3.14159265358979323846;
  return params.camera_height_m + range_m * std::tan(top_elevation_deg * kPi / 180.0);
}

void clearBlobColumns(cv::Mat& mask, const dsp::TrackEstimate& estimate, int window, int max_columns) {
  CV_Assert(mask.type() == CV_8UC1 && !mask.empty() && window >= 1);
  const int w = mask.cols;
  const auto wrap = [w](int x) { return ((x % w) + w) % w; };
  const auto columnHas = [&mask](int x) {
    for (int row = 0; row < mask.rows; ++row)
      if (mask.ptr<std::uint8_t>(row)[x] != 0) return true;
    return false;
  };
  const int budget = std::min(std::max(max_columns, window), w);
  int left = static_cast<int>(std::lround(estimate.x_px)) - window / 2;  // first column cleared
  int right = left + window - 1;                                         // last (unwrapped)
  bool grow_left = true;
  bool grow_right = true;
  while ((grow_left || grow_right) && right - left + 1 < budget) {
    if (grow_left) {
      grow_left = columnHas(wrap(left - 1));
      if (grow_left) --left;
    }
    if (grow_right && right - left + 1 < budget) {
      grow_right = columnHas(wrap(right + 1));
      if (grow_right) ++right;
    }
  }
  for (int x = left; x <= right; ++x) {
    const int column = wrap(x);
    for (int row = 0; row < mask.rows; ++row) mask.ptr<std::uint8_t>(row)[column] = 0;
  }
}

void AlarmLogic::newPass() {
  count_ = 0;
  oldest_ = 0;
  followers_ = {};
  pass_start_m_.reset();
}

AlarmLogic::Remembered AlarmLogic::sighting(const TrackObservation& obs, double azimuth_deg) const {
  Remembered r;
  r.route_m = obs.route_distance_m;
  r.azimuth_deg = azimuth_deg;
  r.stamp_ns = obs.stamp_ns;
  r.has_position = obs.has_position;
  // A foot at or above the horizon, or beyond max_range_m, places nothing on
  // the floor (a walker's legs behind a desk: lab seed 3, a sighting 12 m out
  // moved the walker's memory 6 m from where it was found next, and it
  // alarmed again): somewhere along its bearing.
  r.grounded = obs.range_m < params_.max_range_m;
  r.x_m = obs.x_m;
  r.y_m = obs.y_m;
  r.range_m = obs.range_m;
  r.bearing_rad = obs.bearing_rad;
  if (obs.has_position && r.grounded && !std::isnan(obs.height_m))
    r.stature = obs.height_m >= params_.person_min_height_m ? Stature::kTall : Stature::kShort;
  return r;
}

void AlarmLogic::StatureVotes::add(Stature s) {
  tall += s == Stature::kTall ? 1 : 0;
  short_ += s == Stature::kShort ? 1 : 0;
}

AlarmLogic::Stature AlarmLogic::StatureVotes::verdict() const {
  if (tall == 0 && short_ == 0) return Stature::kUnknown;
  return tall >= short_ ? Stature::kTall : Stature::kShort;
}

AlarmLogic::Stature AlarmLogic::merged(Stature a, Stature b) {
  if (a == Stature::kTall || b == Stature::kTall) return Stature::kTall;
  if (a == Stature::kShort || b == Stature::kShort) return Stature::kShort;
  return Stature::kUnknown;
}

double AlarmLogic::footSpeedMps(const TrackStart& from, const Remembered& seen) {
  const double dt_s = secondsBetween(from.ns, seen.stamp_ns);
  if (!seen.has_position || !(dt_s > 0.0)) return 0.0;
  return std::hypot(seen.x_m - from.x_m, seen.y_m - from.y_m) / dt_s;
}

AlarmLogic::Motion AlarmLogic::motionOf(const TrackStart& from, const Remembered& seen) const {
  if (seen.has_position && !seen.grounded) return Motion::kUnsure;  // no foot: no telling
  if (footSpeedMps(from, seen) <= params_.moving_speed_mps) return Motion::kStill;
  // Shorter than a person it does not walk: its foot moved as its blob was
  // segmented (lab seed 4: the suitcase's foot 6.3 -> 4.9 m and 0.13 m
  // across the view in its half second as a candidate, a walker by its foot).
  if (seen.stature != Stature::kShort && apparentSpeedMps(from, seen) > params_.moving_speed_mps)
    return Motion::kWalking;
  return Motion::kUnsure;  // it moved no more than the range error explains
}

double AlarmLogic::apparentSpeedMps(const TrackStart& from, const Remembered& seen) const {
  const double dt_s = secondsBetween(from.ns, seen.stamp_ns);
  if (!seen.has_position || !(dt_s > 0.0)) return 0.0;
  const double dx = seen.x_m - from.x_m;
  const double dy = seen.y_m - from.y_m;
  const double ux = std::cos(seen.bearing_rad);
  const double uy = std::sin(seen.bearing_rad);
  const double radial = dx * ux + dy * uy;
  const double across = -dx * uy + dy * ux;
  const double range_error = params_.range_error_fraction * std::max(from.range_m, seen.range_m);
  const double radial_beyond_error = std::max(0.0, std::abs(radial) - range_error);
  return std::hypot(across, radial_beyond_error) / dt_s;
}

std::optional<std::size_t> AlarmLogic::findNearByBearing(double route_m, double azimuth_deg,
                                                         std::int64_t stamp_ns) const {
  std::optional<std::size_t> best;
  double best_az = params_.same_object_azimuth_deg;
  for (std::size_t i = 0; i < count_; ++i) {
    const Remembered& o = objects_[i];
    const bool near_on_route = std::abs(o.route_m - route_m) <= params_.same_object_route_m;
    const bool seen_lately = secondsBetween(o.stamp_ns, stamp_ns) <= params_.same_object_gap_s;
    if (!near_on_route && !seen_lately) continue;
    const double az = std::abs(azimuthDifferenceDeg(o.azimuth_deg, azimuth_deg));
    if (az <= best_az) {
      best_az = az;
      best = i;
    }
  }
  return best;
}

std::optional<std::size_t> AlarmLogic::findNear(const Remembered& seen, Motion motion,
                                                const Follower& asking) const {
  if (!seen.has_position) return findNearByBearing(seen.route_m, seen.azimuth_deg, seen.stamp_ns);
  // On the very spot of a remembered object, it is that one, whatever
  // either was judged (a filter that slid onto a still blob makes it look
  // like walking for its first half second) and whoever follows what: the
  // second filter taking up the suitcase as the first follows the walker
  // past it, within max_step_deg, was the walker by the rule below and
  // moved the walker's memory onto the suitcase (corridor seed 2).
  if (const auto here = seen.grounded ? onTheSpotOf(seen) : std::nullopt) return here;
  std::optional<std::size_t> best;
  double best_slack = 0.0;
  for (std::size_t i = 0; i < count_; ++i) {
    const Remembered& o = objects_[i];
    if (!o.has_position) continue;
    // Followed by another filter just now: on the same blob (two filters
    // that found it at once) the same object, elsewhere another one (each
    // next filter's mask lacks the blobs that those before it hold).
    if (seen.stamp_ns - o.stamp_ns <= kJustNowNs && followedByAnother(i, asking)) {
      if (std::abs(azimuthDifferenceDeg(o.azimuth_deg, seen.azimuth_deg)) <= params_.max_step_deg) return i;
      continue;
    }
    const std::optional<double> slack = slackTo(o, seen, motion);
    if (!slack) continue;
    // A sighting that does not walk may be a walker who stopped, unless
    // another filter's candidate just now fits the walker better: that one
    // is it (lab seed 3: the suitcase beside the walker). A walking
    // sighting is not held back by it (lab seed 1, with seeds where the
    // references agree: the suitcase's candidate, its foot jumping, hid the
    // walker's memory from the walker, who alarmed again).
    if (motion != Motion::kWalking && o.motion == Motion::kWalking &&
        claimedByAnotherCandidate(i, seen, *slack, asking))
      continue;
    if (!best || *slack > best_slack) {
      best_slack = *slack;
      best = i;
    }
  }
  return best;
}

AlarmLogic::RobotPosition AlarmLogic::robotAt(const Remembered& seen) {
  return {seen.x_m - seen.range_m * std::cos(seen.bearing_rad),
          seen.y_m - seen.range_m * std::sin(seen.bearing_rad)};
}

AlarmLogic::Remembered AlarmLogic::withHeldRange(const Remembered& before, Remembered seen) const {
  if (!seen.has_position || !before.has_position) return seen;
  const double dt_s = secondsBetween(before.stamp_ns, seen.stamp_ns);
  const double farthest =
      before.range_m * (1.0 + params_.range_error_fraction) + params_.walking_speed_mps * dt_s;
  if (seen.range_m <= farthest) return seen;
  // From the robot where it is now, along the new bearing, at the range the
  // object had.
  const RobotPosition robot = robotAt(seen);
  seen.range_m = before.range_m;
  seen.x_m = robot.x_m + seen.range_m * std::cos(seen.bearing_rad);
  seen.y_m = robot.y_m + seen.range_m * std::sin(seen.bearing_rad);
  return seen;
}

void AlarmLogic::seenInPlace(Remembered& o, const Remembered& seen) {
  o.azimuth_deg = seen.azimuth_deg;
  o.route_m = seen.route_m;
  o.stamp_ns = seen.stamp_ns;
}

double AlarmLogic::fromBearing(const Remembered& o, const Remembered& seen) {
  // The ray from the robot along the sighting's bearing; its nearest point to o.
  const double ux = std::cos(seen.bearing_rad);
  const double uy = std::sin(seen.bearing_rad);
  const RobotPosition robot = robotAt(seen);
  const double along = std::max(0.0, (o.x_m - robot.x_m) * ux + (o.y_m - robot.y_m) * uy);
  return std::hypot(o.x_m - (robot.x_m + along * ux), o.y_m - (robot.y_m + along * uy));
}

bool AlarmLogic::jumped(const Remembered& before, const Remembered& seen) const {
  if (!seen.has_position || !before.has_position || !seen.grounded) return false;
  const double dt_s = secondsBetween(before.stamp_ns, seen.stamp_ns);
  const double step = params_.range_error_fraction * std::max(seen.range_m, before.range_m) +
                      params_.walking_speed_mps * dt_s + kSameSpotM;
  return std::hypot(seen.x_m - before.x_m, seen.y_m - before.y_m) > step;
}

bool AlarmLogic::tallSightingOfShortObject(const Remembered& o, const Remembered& seen) {
  return o.stature == Stature::kShort && seen.stature == Stature::kTall;
}

std::optional<double> AlarmLogic::slackTo(const Remembered& o, const Remembered& seen, Motion motion) const {
  // Someone of a person's height is not the object shorter than a person
  // they pass (lab seed 1 with looser upright blobs: the walker 2.4 m behind
  // the suitcase, 8 degrees off, within the suitcase's range error, took its
  // memory along and the suitcase, seen again, alarmed a second time).
  if (tallSightingOfShortObject(o, seen)) return std::nullopt;
  // A walker that has just stopped is still the walker for a moment.
  constexpr double kWalkerStopsS = 2.0;
  const double gap_s = secondsBetween(o.stamp_ns, seen.stamp_ns);
  const bool both_people = o.stature == Stature::kTall && seen.stature == Stature::kTall;
  double apart = !seen.grounded ? fromBearing(o, seen)
                 : !o.grounded  ? fromBearing(seen, o)
                                : std::hypot(seen.x_m - o.x_m, seen.y_m - o.y_m);
  // A person's range rests on the foot found under the blob, the least sure
  // part of a sighting; its bearing is sure. Two of a person's height seconds
  // apart are one walker if the one is near the other's line of sight
  // (lab seed 3 with saturated_window_pixels 450: the walker passing the
  // robot, its legs lost against the striped floor, was remembered at 7.8 m
  // and seen 0.7 s later at 3 m, 13 degrees on, and alarmed a second time).
  constexpr double kBearingHoldsS = 2.0;
  if (both_people && gap_s <= kBearingHoldsS) apart = std::min(apart, fromBearing(o, seen));
  double allowed = params_.same_place_m + params_.range_error_fraction * std::max(seen.range_m, o.range_m);
  const bool one_walks = o.motion == Motion::kWalking || motion == Motion::kWalking;
  const bool one_still = o.motion == Motion::kStill || motion == Motion::kStill;
  // Two of a person's height are one who walks and stops, however long
  // between (vigil demo: the walker standing at its path's end, 25 s after
  // it was last seen walking, alarmed again).
  if (!one_still || both_people || (o.motion == Motion::kWalking && gap_s <= kWalkerStopsS)) {
    allowed += params_.walking_speed_mps * gap_s;  // it may have walked there
  } else if (one_walks) {
    return std::nullopt;  // a walker is not the suitcase it walks past, nor the other way round
  }
  if (apart > allowed) return std::nullopt;
  return allowed - apart;
}

bool AlarmLogic::claimedByAnotherCandidate(std::size_t index, const Remembered& seen, double slack,
                                           const Follower& asking) const {
  const Remembered& object = objects_[index];
  // A candidate on the very spot of another remembered object is that one
  // (the suitcase the walker left behind, lab seed 2): it claims nothing else.
  // Nor does one on this sighting's spot: both filters on one blob (corridor
  // seed 6, the walker alarmed twice). Otherwise it claims the object when it
  // fits it better by the same rule as this sighting, with its own motion so
  // far.
  for (const Follower& f : followers_) {
    if (&f == &asking || !f.candidate.active) continue;
    const Remembered& other = f.candidate.last;
    if (!other.has_position || seen.stamp_ns - other.stamp_ns > kJustNowNs) continue;
    if (std::hypot(other.x_m - seen.x_m, other.y_m - seen.y_m) <= kSameSpotM) continue;
    if (onTheSpotOf(other, index)) continue;
    const std::optional<double> other_slack = slackTo(object, other, motionOf(f.candidate.first, other));
    if (other_slack && *other_slack > slack) return true;
  }
  return false;
}

std::optional<std::size_t> AlarmLogic::onTheSpotOf(const Remembered& p,
                                                   std::optional<std::size_t> except) const {
  std::optional<std::size_t> nearest;
  double nearest_m = 0.0;
  for (std::size_t i = 0; i < count_; ++i) {
    const Remembered& o = objects_[i];
    if (i == except || !o.has_position) continue;
    const double apart = std::hypot(p.x_m - o.x_m, p.y_m - o.y_m);
    if (apart <= kSameSpotM && (!nearest || apart < nearest_m)) {
      nearest_m = apart;
      nearest = i;
    }
  }
  return nearest;
}

bool AlarmLogic::followedByAnother(std::size_t object, const Follower& asking) const {
  for (const Follower& f : followers_)
    if (&f != &asking && f.following == object) return true;
  return false;
}

AlarmEvent AlarmLogic::remember(const Remembered& seen, Motion motion, const TrackObservation& obs,
                                Follower& follower) {
  // A new object: remember it (overwriting the oldest when full) and alarm.
  std::size_t slot = count_;
  if (count_ < kMaxObjects) {
    ++count_;
  } else {
    slot = oldest_;
    oldest_ = (oldest_ + 1) % kMaxObjects;
    // A filter that followed the object overwritten follows nothing now.
    for (Follower& f : followers_)
      if (f.following == slot) f.following.reset();
  }
  objects_[slot] = seen;  // with its candidate's stature
  objects_[slot].motion = motion;
  follower.following = slot;
  AlarmEvent e;
  e.id = next_id_++;
  e.stamp_ns = obs.stamp_ns;
  e.frame_sequence = obs.frame_sequence;
  e.route_distance_m = obs.route_distance_m;
  e.azimuth_deg = seen.azimuth_deg;
  e.elevation_deg = panorama_.elevationDeg(obs.estimate.y_px);
  e.x_px = obs.estimate.x_px;
  e.y_px = obs.estimate.y_px;
  e.weight_share = obs.estimate.weight_share;
  e.anomaly_pixels = obs.estimate.anomaly_pixels;
  e.method = method_;
  return e;
}

std::optional<AlarmEvent> AlarmLogic::update(const TrackObservation& obs, int target) {
  CV_Assert(target >= 0 && target < kMaxTrackTargets);
  Follower& f = followers_[static_cast<std::size_t>(target)];
  if (!pass_start_m_) pass_start_m_ = obs.route_distance_m;
  if (!obs.confirmed || obs.route_distance_m - *pass_start_m_ < params_.settle_m) {
    f.following.reset();
    f.candidate.active = false;
    return std::nullopt;
  }
  if (!obs.passing) return std::nullopt;
  const double azimuth = panorama_.azimuthDeg(obs.estimate.x_px);
  const Remembered seen = sighting(obs, azimuth);
  if (f.following) {
    Remembered& o = objects_[*f.following];
    Remembered held = withHeldRange(o, seen);
    // A filter on an object shorter than a person that finds one of a
    // person's height has slid onto someone else (slackTo()).
    const bool someone_else = tallSightingOfShortObject(o, held);
    if (std::abs(azimuthDifferenceDeg(azimuth, o.azimuth_deg)) <= params_.max_step_deg && !jumped(o, held) &&
        !someone_else) {
      // The same object, followed. Followed longer, it shows better whether
      // it walks: a walker that came straight at the robot (its motion all
      // along the line of sight, within the range error) is known now.
      if (!held.grounded && o.has_position) {
        seenInPlace(o, held);
        return std::nullopt;
      }
      f.following_stature.add(held.stature);
      held.stature = merged(o.stature, f.following_stature.verdict());
      const Motion motion =
          motionOf(f.following_since, held) == Motion::kWalking ? Motion::kWalking : o.motion;
      o = held;
      o.motion = motion;
      return std::nullopt;
    }
    f.following.reset();  // the filter jumped to another blob: judge it afresh
  }
  Candidate& candidate = f.candidate;
  if (candidate.active &&
      std::abs(azimuthDifferenceDeg(azimuth, candidate.last.azimuth_deg)) > params_.max_step_deg)
    candidate.active = false;
  const TrackStart here{obs.stamp_ns, seen.x_m, seen.y_m, seen.range_m};
  if (!candidate.active) {
    candidate.active = true;
    candidate.first = here;
    candidate.stature = {};
  }
  candidate.stature.add(seen.stature);
  candidate.last = seen;
  candidate.last.stature = candidate.stature.verdict();
  const Remembered& judged = candidate.last;  // this sighting, with the candidate's stature
  const double followed_s = secondsBetween(candidate.first.ns, obs.stamp_ns);
  if (followed_s < params_.alarm_after_s) return std::nullopt;
  const Motion motion = motionOf(candidate.first, judged);
  if (footSpeedMps(candidate.first, judged) > params_.implausible_speed_mps) {
    candidate.first = here;  // not one object yet: follow it afresh
    candidate.stature = {};
    return std::nullopt;
  }
  candidate.active = false;
  f.following_since = candidate.first;
  f.following_stature = candidate.stature;
  if (auto near = findNear(judged, motion, f)) {
    f.following = near;
    Remembered& o = objects_[*near];
    // One of a person's height on the very spot of an object remembered
    // shorter: the two seen as one blob, a walker passing the suitcase (lab
    // seed 5 with upright_min_aspect 1.5: the suitcase's memory became the
    // walker's, and the suitcase, seen again, alarmed twice). Neither memory
    // learns from it (nor from the filter's votes on it), and the filter is
    // judged afresh until the blobs part.
    if (tallSightingOfShortObject(o, judged)) {
      f.following.reset();
      return std::nullopt;
    }
    if (!judged.grounded && o.has_position) {
      seenInPlace(o, judged);
      return std::nullopt;
    }
    // Walking once is a walker; else a still sighting settles an unsure one.
    const Motion was = o.motion;
    const Stature stature = merged(o.stature, judged.stature);
    o = judged;
    o.stature = stature;
    o.motion = (was == Motion::kWalking || motion == Motion::kWalking) ? Motion::kWalking
               : (was == Motion::kStill || motion == Motion::kStill)   ? Motion::kStill
                                                                       : Motion::kUnsure;
    return std::nullopt;
  }
  return remember(judged, motion, obs, f);
}

}  // namespace vigil::app
