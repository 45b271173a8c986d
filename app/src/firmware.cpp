#include "vigil/app/firmware.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "vigil/app/alarm_snapshot.hpp"
#include "vigil/app/image_io.hpp"

namespace vigil::app {

namespace {

// Signed distance travelled between two odometry reports: the displacement
// projected on the mean heading (negative when reversing).
double signedDistance(const drivers::BaseOdometry& from, const drivers::BaseOdometry& to) {
  const double h = 0.5 * (from.heading_rad + to.heading_rad);
  return (to.x_m - from.x_m) * std::cos(h) + (to.y_m - from.y_m) * std::sin(h);
}

}  // namespace

Expected<std::unique_ptr<Firmware>> Firmware::create(const FirmwareParams& params,
                                                     const FirmwareDevices& devices) {
  if (devices.camera == nullptr) return makeError("firmware: no camera configured");
  if (devices.base == nullptr) return makeError("firmware: no base configured");
  if (params.route_file.empty()) return makeError("firmware: no route file configured");
  auto unwarper = dsp::Unwarper::create(
      params.camera.model, {params.camera.image_width, params.camera.image_height}, params.camera.panorama);
  if (!unwarper) return makeError("firmware: camera: " + unwarper.error().message);
  std::optional<dsp::Unwarper> anomaly_unwarper;
  std::unique_ptr<dsp::AnomalyDetector> detector;
  const AnomalyTaskParams& a = params.anomaly;
  if (a.enabled) {
    dsp::PanoramaSpec spec = params.camera.panorama;
    spec.width = a.panorama_width;
    spec.height = a.panorama_height;
    auto u = dsp::Unwarper::create(params.camera.model,
                                   {params.camera.image_width, params.camera.image_height}, spec);
    if (!u) return makeError("firmware: anomaly panorama: " + u.error().message);
    anomaly_unwarper.emplace(std::move(*u));
    auto d = dsp::makeAnomalyDetector(a.method, a.detector);
    if (!d) return makeError("firmware: anomaly: " + d.error().message);
    detector = std::move(*d);
    if (a.tracker.particles < 1 || a.tracker.window < 1 || a.tracker.window % 2 == 0 ||
        a.tracker.roulette_fraction < 0.0 || a.tracker.roulette_fraction > 1.0)
      return makeError("firmware: anomaly: tracker needs >= 1 particle, an odd window, a fraction in [0, 1]");
  }
  return std::unique_ptr<Firmware>(
      new Firmware(params, devices, std::move(*unwarper), std::move(anomaly_unwarper), std::move(detector)));
}

Firmware::Firmware(const FirmwareParams& params, const FirmwareDevices& devices, dsp::Unwarper unwarper,
                   std::optional<dsp::Unwarper> anomaly_unwarper,
                   std::unique_ptr<dsp::AnomalyDetector> detector)
    : params_(params),
      devices_(devices),
      unwarper_(std::move(unwarper)),
      mission_(params.mission),
      selector_(params.selector),
      anomaly_unwarper_(std::move(anomaly_unwarper)),
      detector_(std::move(detector)),
      gate_(params.anomaly.gate) {
  transitions_.reserve(1024);
  teach_frontend_.emplace(unwarper_.mapX(), unwarper_.mapY(), unwarper_.inputSize(),
                          params_.navigator.frame_channels);
  const dsp::PanoramaSpec& spec = unwarper_.spec();
  anomaly_spec_ = anomaly_unwarper_ ? anomaly_unwarper_->spec() : spec;
  if (anomaly_unwarper_)
    anomaly_frontend_.emplace(anomaly_unwarper_->mapX(), anomaly_unwarper_->mapY(),
                              anomaly_unwarper_->inputSize(), 3);
  for (TeachSlot& slot : teach_slots_) {
    slot.images[0].create(spec.height, spec.width, CV_8UC1);
    slot.images[1].create(anomaly_spec_.height, anomaly_spec_.width, CV_8UC3);
  }
  frame_.image.create(params_.camera.image_height, params_.camera.image_width, CV_8UC3);
  if (detector_) {
    const cv::Size size(anomaly_spec_.width, anomaly_spec_.height);
    anomaly_input_.raw.create(params_.camera.image_height, params_.camera.image_width, CV_8UC3);
    tracker_.emplace(size, params_.anomaly.tracker);
    alarm_logic_.emplace(params_.anomaly.alarm, anomaly_spec_, detector_->name());
    for (AlarmSlot& slot : alarm_slots_) {
      slot.live.create(size, CV_8UC3);
      slot.reference.create(size, CV_8UC3);
      slot.mask.create(size, CV_8UC1);
      slot.particles_x.reserve(static_cast<std::size_t>(params_.anomaly.tracker.particles));
      slot.particles_y.reserve(static_cast<std::size_t>(params_.anomaly.tracker.particles));
    }
  }
  // Safe outputs from the start: lamps and siren off.
  driveOutputs(0);
}

void Firmware::apply(const std::optional<MissionTransition>& t) {
  if (!t) return;
  transitions_.push_back(*t);  // capacity reserved at start; the event log drains it
  status_.state = t->to;
}

void Firmware::stopBase(std::int64_t now_ns) {
  devices_.base->send({now_ns, 0.0, 0.0});
  status_.command_linear_mps = 0.0;
  status_.command_angular_radps = 0.0;
}

// ---------------------------------------------------------------------------
// control

void Firmware::control(std::int64_t now_ns) {
  status_.stamp_ns = now_ns;
  status_.state = mission_.state();
  if (devices_.camera->grab(frame_) == drivers::GrabStatus::kOk) {
    have_frame_ = true;
    last_frame_ns_ = frame_.capture_time_ns;
    status_.frame_sequence = frame_.sequence;
  } else {
    // No frame this period: the safety task decides when that is a fault;
    // the robot does not act on a stale image.
    if (mission_.state() == MissionState::kPatrol || mission_.state() == MissionState::kAlarm)
      stopBase(now_ns);
    return;
  }
  drivers::BaseOdometry odometry{};
  const bool have_odometry = devices_.base->latestOdometry(odometry);
  switch (mission_.state()) {
    case MissionState::kTeach:
      controlTeach(now_ns, odometry, have_odometry);
      break;
    case MissionState::kPatrol:
    case MissionState::kAlarm:
      controlPatrol(now_ns, odometry, have_odometry);
      break;
    case MissionState::kIdle:
    case MissionState::kSafeStop:
      stopBase(now_ns);
      break;
  }
  if (have_odometry) {
    last_odometry_ = odometry;
    have_last_odometry_ = true;
  }
}

void Firmware::controlTeach(std::int64_t now_ns, const drivers::BaseOdometry& odometry, bool have_odometry) {
  // The operator drives: the deadman (enable button) or a lost pad gives a
  // zero command in the same call (TeleopMapping).
  drivers::JoystickState pad{};
  drivers::TeleopCommand cmd{};
  if (devices_.joystick != nullptr && devices_.joystick->latest(pad)) cmd = params_.teleop.map(pad);
  if (cmd.enabled) {
    devices_.base->send({now_ns, cmd.linear_mps, cmd.angular_radps});
    status_.command_linear_mps = cmd.linear_mps;
    status_.command_angular_radps = cmd.angular_radps;
  } else {
    stopBase(now_ns);
  }
  if (!have_odometry) return;
  // Paper §3.4: a reference whenever the robot moved 35 cm or turned 5 deg
  // by odometry since the last one (or every 7 cm, by configuration).
  dsp::ReferencePose taken;
  if (!selector_.update({odometry.x_m, odometry.y_m, odometry.heading_rad}, &taken)) return;
  if (teach_count_ == kTeachSlots) {
    ++teach_dropped_;  // the io task fell behind: counted, never blocks the loop
    return;
  }
  TeachSlot& slot = teach_slots_[(teach_head_ + teach_count_) % kTeachSlots];
  teach_frontend_->applyLuma(frame_.image, slot.images[0]);
  (anomaly_frontend_ ? *anomaly_frontend_ : *teach_frontend_).apply(frame_.image, slot.images[1]);
  slot.meta = {teach_index_++, taken.distance_m,  taken.x_m,
               taken.y_m,      taken.heading_rad, frame_.capture_time_ns};
  ++teach_count_;
  status_.references_taught = static_cast<int>(teach_index_);
}

void Firmware::controlPatrol(std::int64_t now_ns, const drivers::BaseOdometry& odometry, bool have_odometry) {
  dsp::OdometryDelta delta{};
  if (have_odometry && have_last_odometry_) {
    delta.distance_m = signedDistance(last_odometry_, odometry);
    delta.heading_rad = odometry.heading_rad - last_odometry_.heading_rad;
  }
  const dsp::NavigationState& nav = navigator_->step(frame_.image, delta, spectra_);
  status_.navigation = nav;
  if (nav.end_of_route) {
    stopBase(now_ns);
    MissionDetail at;
    std::snprintf(at.text.data(), at.text.size(), "at %.2f m", nav.distance_m);
    apply(mission_.handle(MissionInput::kEndOfRoute, now_ns, route_valid_, at));
    if (mission_.state() == MissionState::kPatrol) {
      navigator_->reset();  // looping: from the start again
      startPass();
    }
    return;
  }
  offerAnomalyFrame(nav);
  if (mission_.state() == MissionState::kAlarm && params_.mission.hold_in_alarm) {
    stopBase(now_ns);
    return;
  }
  devices_.base->send({now_ns, nav.linear_mps, nav.angular_radps});
  status_.command_linear_mps = nav.linear_mps;
  status_.command_angular_radps = nav.angular_radps;
}

// ---------------------------------------------------------------------------
// safety

void Firmware::safety(std::int64_t now_ns) {
  const MissionState s = mission_.state();
  const bool moving_mission =
      s == MissionState::kTeach || s == MissionState::kPatrol || s == MissionState::kAlarm;
  drivers::BaseOdometry odometry{};
  const bool have_odometry = devices_.base->latestOdometry(odometry);
  const bool camera_silent = !have_frame_ || now_ns - last_frame_ns_ > params_.safety.camera_timeout_ns;
  const bool base_silent = !have_odometry || now_ns - odometry.stamp_ns > params_.safety.base_timeout_ns;
  const bool fault = camera_silent || base_silent || odometry.estop;
  if (moving_mission && fault) {
    stopBase(now_ns);  // at once, not at the next control period
    // Formatted into the fixed-size detail: the safety task does not allocate.
    MissionDetail why;
    if (camera_silent) {
      std::snprintf(why.text.data(), why.text.size(), "camera silent %lld ms",
                    static_cast<long long>(have_frame_ ? (now_ns - last_frame_ns_) / 1'000'000 : -1));
    } else if (base_silent) {
      std::snprintf(why.text.data(), why.text.size(), "base link silent %lld ms",
                    static_cast<long long>(have_odometry ? (now_ns - odometry.stamp_ns) / 1'000'000 : -1));
    } else {
      std::snprintf(why.text.data(), why.text.size(), "e-stop pressed");
    }
    if (s == MissionState::kTeach) abandon_teach_ = true;  // the io task removes the half route
    apply(mission_.handle(MissionInput::kFault, now_ns, route_valid_, why));
  } else if (s == MissionState::kSafeStop) {
    stopBase(now_ns);
    if (!fault && mission_.faultActive())
      apply(mission_.handle(MissionInput::kFaultCleared, now_ns, route_valid_));
  }
}

// ---------------------------------------------------------------------------
// io

void Firmware::press(MissionInput button, std::int64_t now_ns) {
  const MissionState before = mission_.state();
  if (button == MissionInput::kTeachButton && before == MissionState::kTeach) {
    finish_teach_requested_ = true;  // the io task saves the route, then TEACH ends
    return;
  }
  if (button == MissionInput::kPatrolButton && before == MissionState::kIdle) {
    auto loaded = loadRoute();
    route_valid_ = static_cast<bool>(loaded);
    route_problem_ = loaded ? MissionDetail{} : MissionDetail::of(loaded.error().message);
  }
  apply(mission_.handle(button, now_ns, route_valid_, route_valid_ ? MissionDetail{} : route_problem_));
  if (before == MissionState::kIdle && mission_.state() == MissionState::kTeach) startTeach(now_ns);
  if (mission_.state() == MissionState::kPatrol && before != MissionState::kPatrol &&
      before != MissionState::kAlarm) {
    navigator_->reset();
    startPass();
  }
}

void Firmware::startTeach(std::int64_t now_ns) {
  RouteHeaderInfo info;
  const dsp::PanoramaSpec& spec = unwarper_.spec();
  info.images.push_back({"nav_grey", spec.width, spec.height, CV_8UC1});
  info.images.push_back({"anomaly_colour", anomaly_spec_.width, anomaly_spec_.height, CV_8UC3});
  auto writer = RouteWriter::create(params_.route_file, formatCameraConfig(params_.camera), info);
  if (!writer) {
    apply(mission_.handle(MissionInput::kRouteSaveFailed, now_ns, route_valid_,
                          MissionDetail::of(writer.error().message)));
    return;
  }
  writer_.emplace(std::move(*writer));
  selector_ = dsp::ReferenceSelector(params_.selector);
  teach_head_ = teach_count_ = 0;
  teach_index_ = 0;
  teach_dropped_ = 0;
  status_.references_taught = 0;
}

void Firmware::drainTeachSlots(std::int64_t now_ns) {
  while (teach_count_ > 0 && writer_) {
    TeachSlot& slot = teach_slots_[teach_head_];
    if (auto r = writer_->append(slot.meta, std::span<const cv::Mat>(slot.images)); !r) {
      writer_.reset();
      apply(mission_.handle(MissionInput::kRouteSaveFailed, now_ns, route_valid_,
                            MissionDetail::of(r.error().message)));
      teach_count_ = 0;
      return;
    }
    teach_head_ = (teach_head_ + 1) % kTeachSlots;
    --teach_count_;
  }
}

void Firmware::finishTeach(std::int64_t now_ns) {
  finish_teach_requested_ = false;
  drainTeachSlots(now_ns);
  if (!writer_) return;
  auto committed = writer_->commit();
  const std::size_t count = writer_->count();
  writer_.reset();
  if (!committed) {
    apply(mission_.handle(MissionInput::kRouteSaveFailed, now_ns, route_valid_,
                          MissionDetail::of(committed.error().message)));
    return;
  }
  std::string what = std::to_string(count) + " references";
  if (teach_dropped_ > 0) what += ", " + std::to_string(teach_dropped_) + " dropped";
  route_valid_ = false;  // a new route: loaded afresh at the next patrol
  apply(mission_.handle(MissionInput::kRouteSaved, now_ns, route_valid_, MissionDetail::of(what)));
}

void Firmware::io(std::int64_t now_ns) {
  if (abandon_teach_) {
    // A teach run cut short by a fault is not a route: the temporary file
    // goes, the previous route (if any) stays.
    abandon_teach_ = false;
    writer_.reset();
    teach_count_ = 0;
    finish_teach_requested_ = false;
  }
  if (mission_.state() == MissionState::kTeach) {
    drainTeachSlots(now_ns);
    if (finish_teach_requested_) finishTeach(now_ns);
  }
  writeAlarms();
  driveOutputs(now_ns);
}

Expected<void> Firmware::loadRoute() {
  auto reader = RouteReader::open(params_.route_file);
  if (!reader) return makeError(reader.error().message);
  // The route must have been taught with this camera's panorama.
  const auto& images = reader->header().info.images;
  const dsp::PanoramaSpec& spec = unwarper_.spec();
  if (images.empty() || images[0].width_px != spec.width || images[0].height_px != spec.height ||
      images[0].cv_type != CV_8UC1)
    return makeError(reader->path().string() + ": taught with a different panorama size than the camera's " +
                     std::to_string(spec.width) + "x" + std::to_string(spec.height));
  std::vector<dsp::ReferencePose> poses;
  poses.reserve(reader->count());
  for (const auto& m : reader->metas()) poses.push_back({m.distance_m, m.x_m, m.y_m, m.heading_rad});
  navigator_.reset();
  route_.emplace(poses);
  navigator_ = std::make_unique<dsp::Navigator>(*route_, unwarper_, params_.navigator);
  colour_refs_.clear();
  if (detector_) {
    if (images.size() < 2 || images[1].width_px != anomaly_spec_.width ||
        images[1].height_px != anomaly_spec_.height || images[1].cv_type != CV_8UC3)
      return makeError(reader->path().string() +
                       ": taught with a different anomaly panorama than the configured " +
                       std::to_string(anomaly_spec_.width) + "x" + std::to_string(anomaly_spec_.height));
    colour_refs_.reserve(reader->count());
  }
  // One pass over the file: the grey image becomes the navigation's
  // spectrum, the colour one (when detecting) the anomaly reference.
  spectra_.spectra().assign(reader->count(), {});
  std::vector<cv::Mat> loaded;
  for (std::size_t i = 0; i < reader->count(); ++i) {
    if (auto r = reader->loadImages(i, loaded); !r) return makeError(r.error().message);
    navigator_->computeReferenceSpectrum(loaded[0], spectra_.spectra()[i]);
    if (detector_) colour_refs_.push_back(loaded[1].clone());
  }
  return {};
}

// ---------------------------------------------------------------------------
// anomaly

void Firmware::startPass() {
  anomaly_input_.full = false;
  if (!detector_) return;
  tracker_->reset(params_.anomaly.tracker.seed);
  gate_.reset();
  alarm_logic_->newPass();
}

void Firmware::offerAnomalyFrame(const dsp::NavigationState& nav) {
  if (!detector_ || colour_refs_.empty()) return;
  if (anomaly_input_.full) {
    ++anomaly_status_.frames_dropped;  // the anomaly task is busy: drop, never queue
    return;
  }
  frame_.image.copyTo(anomaly_input_.raw);  // same size: no allocation
  anomaly_input_.nav = nav;
  anomaly_input_.stamp_ns = frame_.capture_time_ns;
  anomaly_input_.sequence = frame_.sequence;
  anomaly_input_.full = true;
}

void Firmware::anomaly(std::int64_t now_ns) {
  if (!anomaly_input_.full) return;
  AnomalyInput& in = anomaly_input_;
  const MissionState state = mission_.state();
  const int n = static_cast<int>(colour_refs_.size());
  const dsp::NavigationState& nav = in.nav;
  // The reference nearer to the estimate is the one compared (§4); the other
  // bracketing one is the second opinion for methods that use it.
  const bool front_nearer = nav.bracket_fraction >= 0.5;
  const int matched = front_nearer ? nav.bracket_front : nav.bracket_behind;
  int other = front_nearer ? nav.bracket_behind : nav.bracket_front;
  if (!detector_ || !route_ || (state != MissionState::kPatrol && state != MissionState::kAlarm) ||
      matched < 0 || matched >= n) {
    in.full = false;
    return;
  }
  if (other < 0 || other >= n) other = matched;
  anomaly_frontend_->apply(in.raw, anomaly_live_);
  // theta_delta is relative to the route's heading at the estimate; each
  // reference was taken at its own heading (algorithms.md §4), so each is
  // rolled by its own relative orientation.
  const double heading_here = route_->headingAt(nav.distance_m);
  const int w = anomaly_spec_.width;
  dsp::rollColumns(
      colour_refs_[static_cast<std::size_t>(matched)],
      dsp::liveShiftColumns(nav.theta_delta_rad + heading_here - route_->referenceHeading(matched), w),
      anomaly_ref_);
  other_is_matched_ = other == matched;
  if (other != matched) {
    dsp::rollColumns(
        colour_refs_[static_cast<std::size_t>(other)],
        dsp::liveShiftColumns(nav.theta_delta_rad + heading_here - route_->referenceHeading(other), w),
        anomaly_ref_other_);
    detector_->detectBracketed(anomaly_live_, anomaly_ref_, anomaly_ref_other_, anomaly_mask_);
  } else {
    detector_->detect(anomaly_live_, anomaly_ref_, anomaly_mask_);
  }
  // Paper §5: the particle filter on the mask, the gate for persistence.
  const dsp::TrackEstimate& estimate = tracker_->step(anomaly_mask_);
  gate_.update(estimate);
  AnomalyStatus& st = anomaly_status_;
  st.stamp_ns = in.stamp_ns;
  st.frame_sequence = in.sequence;
  ++st.frames_processed;
  st.route_distance_m = nav.distance_m;
  st.reference = matched;
  st.anomaly_pixels = cv::countNonZero(anomaly_mask_);
  st.estimate = estimate;
  st.track_confirmed = gate_.present();
  const auto alarm = alarm_logic_->update(
      {in.stamp_ns, in.sequence, nav.distance_m, estimate, gate_.present(), gate_.passes(estimate)});
  in.full = false;
  if (!alarm) return;
  st.alarms = alarm_logic_->alarmsRaised();
  if (alarm_count_ == kAlarmSlots) {
    ++alarms_dropped_;  // io is behind: the alarm still fires, its snapshot is lost
  } else {
    AlarmSlot& slot = alarm_slots_[(alarm_head_ + alarm_count_) % kAlarmSlots];
    slot.event = *alarm;
    anomaly_live_.copyTo(slot.live);
    anomaly_ref_.copyTo(slot.reference);
    anomaly_mask_.copyTo(slot.mask);
    slot.particles_x.assign(tracker_->xs().begin(), tracker_->xs().end());
    slot.particles_y.assign(tracker_->ys().begin(), tracker_->ys().end());
    ++alarm_count_;
  }
  MissionDetail why;
  std::snprintf(why.text.data(), why.text.size(),
                "alarm %u (%.*s): azimuth %.0f deg, elevation %.0f deg, at %.2f m", alarm->id,
                static_cast<int>(alarm->methodName().size()), alarm->methodName().data(), alarm->azimuth_deg,
                alarm->elevation_deg, alarm->route_distance_m);
  apply(mission_.handle(MissionInput::kAnomalyAlarm, now_ns, route_valid_, why));
}

// ---------------------------------------------------------------------------
// io: alarm snapshots, the event log, lamps and siren

void Firmware::writeAlarms() {
  while (alarm_count_ > 0) {
    AlarmSlot& slot = alarm_slots_[alarm_head_];
    const AlarmEvent& e = slot.event;
    if (!params_.anomaly.events_dir.empty() && events_file_ok_) {
      char stem[32];
      std::snprintf(stem, sizeof stem, "alarm_%04u.png", e.id);
      const std::filesystem::path snapshot = params_.anomaly.events_dir / stem;
      const cv::Mat sheet = composeAlarmSnapshot(slot.live, slot.reference, slot.mask, slot.particles_x,
                                                 slot.particles_y, e, params_.anomaly.tracker.window);
      const auto written = writeImage(snapshot, sheet);
      nlohmann::json line{{"kind", "alarm"},
                          {"id", e.id},
                          {"t_s", static_cast<double>(e.stamp_ns) / 1e9},
                          {"frame", e.frame_sequence},
                          {"route_distance_m", e.route_distance_m},
                          {"azimuth_deg", e.azimuth_deg},
                          {"elevation_deg", e.elevation_deg},
                          {"x_px", e.x_px},
                          {"y_px", e.y_px},
                          {"weight_share", e.weight_share},
                          {"anomaly_pixels", e.anomaly_pixels},
                          {"method", std::string(e.methodName())},
                          {"snapshot", written ? std::string(stem) : std::string()}};
      std::ofstream log(params_.anomaly.events_dir / "events.jsonl", std::ios::app);
      log << line.dump() << '\n';
      if (!log) events_file_ok_ = false;  // reported once through the status; alarms still fire
    }
    alarms_.push_back(e);
    alarm_head_ = (alarm_head_ + 1) % kAlarmSlots;
    --alarm_count_;
  }
}

void Firmware::driveOutputs(std::int64_t now_ns) {
  if (devices_.outputs == nullptr) return;
  const MissionState s = mission_.state();
  // ALARM: lamp and siren until the reset button. SAFE_STOP: the fault lamp
  // blinks at 1 Hz. Everything else: off.
  const bool blink_on = (now_ns / 500'000'000) % 2 == 0;
  devices_.outputs->set(drivers::GpioOutput::kAlarmLamp, s == MissionState::kAlarm, now_ns);
  devices_.outputs->set(drivers::GpioOutput::kSiren, s == MissionState::kAlarm, now_ns);
  devices_.outputs->set(drivers::GpioOutput::kFaultLamp, s == MissionState::kSafeStop && blink_on, now_ns);
}

}  // namespace vigil::app
