#include "vigil/app/firmware.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>

#include <spdlog/spdlog.h>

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
  if (!(params.tasks.control_hz >= 1.0 && params.tasks.control_hz <= 30.0))
    return makeError("firmware: the control rate must be 1-30 Hz");
  if (!(params.tasks.safety_hz >= 10.0 && params.tasks.safety_hz <= 1000.0))
    return makeError("firmware: the safety rate must be 10-1000 Hz");
  if (params.safety.control_miss_limit < 1)
    return makeError("firmware: safety: control_miss_limit must be >= 1");
  if (!(params.safety.confidence_floor >= 0.0 && params.safety.confidence_floor < 1.0) ||
      !(params.safety.confidence_slow_factor > 0.0 && params.safety.confidence_slow_factor <= 1.0))
    return makeError(
        "firmware: safety: confidence_floor must be in [0, 1), confidence_slow_factor in (0, 1]");
  std::unique_ptr<Firmware> fw(
      new Firmware(params, devices, std::move(*unwarper), std::move(anomaly_unwarper), std::move(detector)));
  if (!params.events_dir.empty()) {
    auto log = EventLog::open(params.events_dir);
    if (!log) return makeError("firmware: " + log.error().message);
    fw->event_log_ = std::move(*log);
  }
  return fw;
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
      detector_(std::move(detector)) {
  transitions_.reserve(kTransitionHistory);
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
    CV_Assert(params_.anomaly.targets >= 1 && params_.anomaly.targets <= kMaxTrackTargets);
    targets_.reserve(static_cast<std::size_t>(params_.anomaly.targets));
    for (int k = 0; k < params_.anomaly.targets; ++k) {
      dsp::ParticleTrackerParams tp = params_.anomaly.tracker;
      tp.seed += static_cast<std::uint64_t>(k);  // one cloud per target, each reproducible
      targets_.push_back({dsp::ParticleTracker(size, tp), dsp::TrackGate(params_.anomaly.gate)});
    }
    target_mask_.create(size, CV_8UC1);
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

std::optional<MissionTransition> Firmware::transition(MissionInput input, std::int64_t now_ns,
                                                      const MissionDetail& detail) {
  // Every task takes transitions (control: end of route; safety: faults;
  // io: buttons, the route store; anomaly: alarms): one short critical
  // section, priority-inheriting so that a low-priority holder is not
  // preempted while the control task waits.
  const std::lock_guard<rtos::PiMutex> lock(mission_mutex_);
  auto t = mission_.handle(input, now_ns, route_valid_.load(std::memory_order_acquire), detail);
  apply(t);
  return t;
}

bool Firmware::faultActive() const {
  const std::lock_guard<rtos::PiMutex> lock(mission_mutex_);
  return mission_.faultActive();
}

void Firmware::apply(const std::optional<MissionTransition>& t) {
  if (!t) return;
  // Capacity reserved at start and never grown: the tasks that take
  // transitions do not allocate. The io task writes them to the event log.
  if (transitions_.size() < kTransitionHistory)
    transitions_.push_back(*t);
  else
    ++transitions_dropped_;
  if (t->to == MissionState::kSafeStop) interrupted_.store(t->from, std::memory_order_relaxed);
  state_.store(t->to, std::memory_order_release);
}

void Firmware::raiseFault(Fault fault, const MissionDetail& why, std::int64_t now_ns) {
  stopBase(now_ns, false);  // at once, not at the next control period
  if (state() == MissionState::kTeach)
    abandon_teach_.store(true, std::memory_order_release);  // the io task removes the half route
  fault_ = fault;
  transition(MissionInput::kFault, now_ns, why);
}

void Firmware::controlFinished(std::int64_t release_ns, std::int64_t finished_ns) {
  const std::int64_t period = periodNs(params_.tasks.control_hz);
  if (finished_ns > release_ns + period) {
    control_misses_in_row_.fetch_add(1, std::memory_order_relaxed);
    control_misses_total_.fetch_add(1, std::memory_order_relaxed);
  } else {
    control_misses_in_row_.store(0, std::memory_order_relaxed);
  }
}

void Firmware::stopBase(std::int64_t now_ns, bool from_control) {
  devices_.base->send({now_ns, 0.0, 0.0});
  if (!from_control) return;  // the status is the control task's
  status_.command_linear_mps = 0.0;
  status_.command_angular_radps = 0.0;
}

// ---------------------------------------------------------------------------
// control

void Firmware::control(std::int64_t now_ns) {
  const MissionState mission_state = state();
  status_.stamp_ns = now_ns;
  status_.state = mission_state;
  if (devices_.camera->grab(frame_) == drivers::GrabStatus::kOk) {
    last_frame_atomic_ns_.store(frame_.capture_time_ns, std::memory_order_release);
    status_.frame_sequence = frame_.sequence;
  } else {
    // No frame this period: the safety task decides when that is a fault;
    // the robot does not act on a stale image.
    if (mission_state == MissionState::kPatrol || mission_state == MissionState::kAlarm) stopBase(now_ns);
    return;
  }
  drivers::BaseOdometry odometry{};
  const bool have_odometry = devices_.base->latestOdometry(odometry);
  switch (mission_state) {
    case MissionState::kTeach:
      controlTeach(now_ns, odometry, have_odometry);
      break;
    case MissionState::kPatrol:
    case MissionState::kAlarm:
      controlPatrol(now_ns, odometry, have_odometry);
      break;
    case MissionState::kSafeStop:
      stopBase(now_ns);
      // Out of a patrol the localiser keeps looking (the robot may be pushed
      // back onto the route by hand) so that the safety task can tell when
      // its confidence is back and the patrol button may resume.
      if (const MissionState i = interrupted_.load(std::memory_order_relaxed);
          i == MissionState::kPatrol || i == MissionState::kAlarm)
        if (navigator_ && route_valid_.load(std::memory_order_acquire))
          stepNavigator(now_ns, odometry, have_odometry);
      break;
    case MissionState::kIdle:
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
  const bool have_pad = devices_.joystick != nullptr && devices_.joystick->latest(pad) && pad.connected;
  if (have_pad) cmd = params_.teleop.map(pad);
  // The deadman let go while the stick still asks for motion, or the pad
  // gone, in the middle of a drive: the operator dropped it. The command is
  // zero in this same call; the safety task makes it a SAFE_STOP.
  bool dropped = false;
  if (teach_driving_ && !cmd.enabled) {
    if (!have_pad) {
      dropped = teach_pad_seen_;
    } else {
      drivers::JoystickState held = pad;
      held.buttons |= 1U << static_cast<unsigned>(params_.teleop.enable_button);
      const drivers::TeleopCommand would = params_.teleop.map(held);
      dropped = would.linear_mps != 0.0 || would.angular_radps != 0.0;
    }
  }
  if (have_pad) teach_pad_seen_ = true;
  teach_driving_ = cmd.enabled && (cmd.linear_mps != 0.0 || cmd.angular_radps != 0.0);
  if (dropped && params_.safety.deadman_fault) {
    std::int64_t none = -1;
    deadman_dropped_ns_.compare_exchange_strong(none, now_ns, std::memory_order_release);
  }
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
  // The slots are a single-producer / single-consumer ring: control fills,
  // io writes to the route file; each side publishes its counter.
  const std::size_t filled = teach_filled_.load(std::memory_order_relaxed);
  if (filled - teach_written_.load(std::memory_order_acquire) == kTeachSlots) {
    teach_dropped_.fetch_add(1, std::memory_order_relaxed);  // io fell behind: counted, never blocks the loop
    return;
  }
  TeachSlot& slot = teach_slots_[filled % kTeachSlots];
  teach_frontend_->applyLuma(frame_.image, slot.images[0]);
  (anomaly_frontend_ ? *anomaly_frontend_ : *teach_frontend_).apply(frame_.image, slot.images[1]);
  slot.meta = {teach_index_++, taken.distance_m,  taken.x_m,
               taken.y_m,      taken.heading_rad, frame_.capture_time_ns};
  teach_filled_.store(filled + 1, std::memory_order_release);
  status_.references_taught = static_cast<int>(teach_index_);
}

const dsp::NavigationState& Firmware::stepNavigator(std::int64_t now_ns,
                                                    const drivers::BaseOdometry& odometry,
                                                    bool have_odometry) {
  dsp::OdometryDelta delta{};
  if (have_odometry && have_last_odometry_) {
    delta.distance_m = signedDistance(last_odometry_, odometry);
    delta.heading_rad = odometry.heading_rad - last_odometry_.heading_rad;
  }
  const dsp::NavigationState& nav = navigator_->step(frame_.image, delta, spectra_);
  status_.navigation = nav;
  trackConfidence(nav, now_ns);
  return nav;
}

void Firmware::controlPatrol(std::int64_t now_ns, const drivers::BaseOdometry& odometry, bool have_odometry) {
  const dsp::NavigationState& nav = stepNavigator(now_ns, odometry, have_odometry);
  if (nav.end_of_route) {
    stopBase(now_ns);
    MissionDetail at;
    std::snprintf(at.text.data(), at.text.size(), "at %.2f m", nav.distance_m);
    const auto t = transition(MissionInput::kEndOfRoute, now_ns, at);
    if (t && t->to == MissionState::kPatrol) {
      navigator_->reset();  // looping: from the start again
      startPass();
    }
    return;
  }
  offerAnomalyFrame(nav, odometry, have_odometry);
  if (state() == MissionState::kAlarm && params_.mission.hold_in_alarm) {
    stopBase(now_ns);
    return;
  }
  // Unsure where it is: slower, so that the localiser sees more frames per
  // metre before the safety task gives up (SafetyParams).
  const double scale =
      localised_.load(std::memory_order_relaxed) ? 1.0 : params_.safety.confidence_slow_factor;
  devices_.base->send({now_ns, scale * nav.linear_mps, scale * nav.angular_radps});
  status_.command_linear_mps = scale * nav.linear_mps;
  status_.command_angular_radps = scale * nav.angular_radps;
}

void Firmware::trackConfidence(const dsp::NavigationState& nav, std::int64_t now_ns) {
  const bool localised = nav.confidence_mass >= params_.safety.confidence_floor;
  localised_.store(localised, std::memory_order_relaxed);
  // Held still in ALARM the robot goes nowhere, so an uncertain place is no
  // hazard there, and the 1 s must not run out before it moves again (a
  // large object beside it keeps the mass low while it waits for the reset):
  // the clock starts when it drives on, at half speed.
  const bool held = state() == MissionState::kAlarm && params_.mission.hold_in_alarm;
  if (localised || held) {
    low_confidence_since_ns_.store(-1, std::memory_order_relaxed);
  } else {
    std::int64_t none = -1;
    low_confidence_since_ns_.compare_exchange_strong(none, now_ns, std::memory_order_relaxed);
  }
}

// ---------------------------------------------------------------------------
// safety

void Firmware::safety(std::int64_t now_ns) {
  const MissionState s = state();
  const bool moving_mission =
      s == MissionState::kTeach || s == MissionState::kPatrol || s == MissionState::kAlarm;
  const bool patrolling = s == MissionState::kPatrol || s == MissionState::kAlarm;
  drivers::BaseOdometry odometry{};
  const bool have_odometry = devices_.base->latestOdometry(odometry);
  const std::int64_t last_frame_ns = last_frame_atomic_ns_.load(std::memory_order_acquire);
  const bool camera_silent = last_frame_ns < 0 || now_ns - last_frame_ns > params_.safety.camera_timeout_ns;
  const bool base_silent = !have_odometry || now_ns - odometry.stamp_ns > params_.safety.base_timeout_ns;
  const int misses = control_misses_in_row_.load(std::memory_order_relaxed);
  const bool deadline = misses >= params_.safety.control_miss_limit;
  const std::int64_t low_since = low_confidence_since_ns_.load(std::memory_order_relaxed);
  const bool lost = low_since >= 0 && now_ns - low_since >= params_.safety.confidence_timeout_ns;
  const std::int64_t dropped_at = deadman_dropped_ns_.exchange(-1, std::memory_order_acquire);

  if (moving_mission) {
    // Formatted into the fixed-size detail: the safety task does not allocate.
    MissionDetail why;
    Fault fault = Fault::kNone;
    if (camera_silent) {
      fault = Fault::kCamera;
      std::snprintf(why.text.data(), why.text.size(), "camera silent %lld ms",
                    static_cast<long long>(last_frame_ns >= 0 ? (now_ns - last_frame_ns) / 1'000'000 : -1));
    } else if (base_silent) {
      fault = Fault::kBase;
      std::snprintf(why.text.data(), why.text.size(), "base link silent %lld ms",
                    static_cast<long long>(have_odometry ? (now_ns - odometry.stamp_ns) / 1'000'000 : -1));
    } else if (odometry.estop) {
      fault = Fault::kEstop;
      std::snprintf(why.text.data(), why.text.size(), "e-stop pressed");
    } else if (deadline) {
      fault = Fault::kDeadline;
      std::snprintf(why.text.data(), why.text.size(), "control missed %d deadlines in a row", misses);
    } else if (s == MissionState::kTeach && dropped_at >= 0) {
      fault = Fault::kDeadman;
      std::snprintf(why.text.data(), why.text.size(), "teach deadman released while driving");
    } else if (patrolling && lost) {
      fault = Fault::kLocalisation;
      std::snprintf(why.text.data(), why.text.size(), "localisation lost: confidence below %.2f for %lld ms",
                    params_.safety.confidence_floor,
                    static_cast<long long>((now_ns - low_since) / 1'000'000));
    }
    if (fault != Fault::kNone) raiseFault(fault, why, now_ns);
    return;
  }
  if (s != MissionState::kSafeStop) return;
  stopBase(now_ns, false);
  if (!faultActive()) {
    // Cleared, waiting for a button: a device going quiet again re-arms it.
    if (camera_silent || base_silent || odometry.estop) transition(MissionInput::kFault, now_ns);
    return;
  }
  // The fault is over when what caused it is: the camera and base are back
  // (and the e-stop released) whatever the cause, plus the cause's own test.
  bool cleared = !camera_silent && !base_silent && !odometry.estop;
  if (fault_ == Fault::kDeadline) cleared = cleared && misses == 0;
  if (fault_ == Fault::kLocalisation) cleared = cleared && localised_.load(std::memory_order_relaxed);
  if (cleared) {
    transition(MissionInput::kFaultCleared, now_ns);
    fault_ = Fault::kNone;
  }
}

void Firmware::press(MissionInput button, std::int64_t now_ns) {
  const MissionState before = state();
  if (button == MissionInput::kTeachButton && before == MissionState::kTeach) {
    finish_teach_requested_ = true;  // the io task saves the route, then TEACH ends
    return;
  }
  // What a mission needs is made ready before its state is entered: the
  // control task acts on the state as soon as it sees it.
  bool teach_ready = false;
  if (button == MissionInput::kTeachButton && before == MissionState::kIdle) {
    auto started = startTeach();
    if (!started) {
      refusal_ = MissionDetail::of("teach refused: " + started.error().message);
      refusal_pending_ = true;
      return;
    }
    teach_ready = true;
  }
  if (button == MissionInput::kPatrolButton && before == MissionState::kIdle) {
    auto loaded = loadRoute();
    route_valid_.store(static_cast<bool>(loaded), std::memory_order_release);
    route_problem_ = loaded ? MissionDetail{} : MissionDetail::of(loaded.error().message);
    if (loaded) {
      // A fresh patrol starts at the route's start; one resumed out of
      // SAFE_STOP goes on from where the localiser is.
      navigator_->reset();
      startPass();
    }
  }
  const bool valid = route_valid_.load(std::memory_order_acquire);
  const auto t = transition(button, now_ns, valid ? MissionDetail{} : route_problem_);
  if (button == MissionInput::kPatrolButton && before == MissionState::kIdle &&
      (!t || t->to != MissionState::kPatrol)) {
    refusal_ = route_problem_.view().empty() ? MissionDetail::of("patrol refused") : route_problem_;
    refusal_pending_ = true;  // the io task logs why and blinks the fault lamp
  }
  if (teach_ready && (!t || t->to != MissionState::kTeach)) writer_.reset();  // a fault came in between
}

Expected<void> Firmware::startTeach() {
  RouteHeaderInfo info;
  const dsp::PanoramaSpec& spec = unwarper_.spec();
  info.images.push_back({"nav_grey", spec.width, spec.height, CV_8UC1});
  info.images.push_back({"anomaly_colour", anomaly_spec_.width, anomaly_spec_.height, CV_8UC3});
  auto writer = RouteWriter::create(params_.route_file, formatCameraConfig(params_.camera), info);
  if (!writer) return writer.error();
  writer_.emplace(std::move(*writer));
  selector_ = dsp::ReferenceSelector(params_.selector);
  teach_filled_.store(0, std::memory_order_relaxed);
  teach_written_.store(0, std::memory_order_relaxed);
  teach_index_ = 0;
  teach_dropped_.store(0, std::memory_order_relaxed);
  teach_driving_ = false;
  teach_pad_seen_ = false;
  deadman_dropped_ns_.store(-1, std::memory_order_relaxed);
  return {};
}

void Firmware::drainTeachSlots(std::int64_t now_ns) {
  std::size_t written = teach_written_.load(std::memory_order_relaxed);
  while (writer_ && written != teach_filled_.load(std::memory_order_acquire)) {
    TeachSlot& slot = teach_slots_[written % kTeachSlots];
    if (auto r = writer_->append(slot.meta, std::span<const cv::Mat>(slot.images)); !r) {
      writer_.reset();
      transition(MissionInput::kRouteSaveFailed, now_ns, MissionDetail::of(r.error().message));
      teach_written_.store(teach_filled_.load(std::memory_order_acquire), std::memory_order_release);
      return;
    }
    teach_written_.store(++written, std::memory_order_release);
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
    transition(MissionInput::kRouteSaveFailed, now_ns, MissionDetail::of(committed.error().message));
    return;
  }
  std::string what = std::to_string(count) + " references";
  if (const auto dropped = teach_dropped_.load(std::memory_order_relaxed); dropped > 0)
    what += ", " + std::to_string(dropped) + " dropped";
  route_valid_.store(false, std::memory_order_release);  // a new route: loaded afresh at the next patrol
  transition(MissionInput::kRouteSaved, now_ns, MissionDetail::of(what));
}

void Firmware::io(std::int64_t now_ns) {
  // A real base's link (the Pioneer's serial port) does its non-blocking
  // I/O here, first, so that the file work below cannot delay it: at 20 Hz
  // the link is serviced every 50 ms (BaseDriver::service()).
  devices_.base->service(now_ns);
  // The gamepad's reads (evdev) likewise: non-blocking, before the files.
  // GPIO buttons need no call of their own: nextPress() drains the edges.
  if (devices_.joystick != nullptr) devices_.joystick->service(now_ns);
  if (devices_.buttons != nullptr) {
    drivers::ButtonPress p;
    while (devices_.buttons->nextPress(p)) {
      switch (p.button) {
        case drivers::GpioButton::kTeach:
          press(MissionInput::kTeachButton, now_ns);
          break;
        case drivers::GpioButton::kPatrol:
          press(MissionInput::kPatrolButton, now_ns);
          break;
        case drivers::GpioButton::kReset:
          press(MissionInput::kResetButton, now_ns);
          break;
      }
    }
  }
  if (abandon_teach_.exchange(false, std::memory_order_acq_rel)) {
    // A teach run cut short by a fault is not a route: the temporary file
    // goes, the previous route (if any) stays.
    writer_.reset();
    teach_written_.store(teach_filled_.load(std::memory_order_acquire), std::memory_order_release);
    finish_teach_requested_ = false;
  }
  if (state() == MissionState::kTeach) {
    drainTeachSlots(now_ns);
    if (finish_teach_requested_) finishTeach(now_ns);
  }
  writeAlarms();
  writeTransitions();
  logLoopCounters(now_ns);
  if (refusal_pending_) {
    refusal_pending_ = false;
    event_log_.note(now_ns, "refused", refusal_.view());
    refusal_blink_until_ns_ = now_ns + 2'000'000'000;
  }
  driveOutputs(now_ns);
}

void Firmware::logLoopCounters(std::int64_t now_ns) {
  // The loop paths never log; what they count is logged from here, at most
  // once per kCounterLogPeriodNs and only when it changed.
  if (now_ns < next_counter_log_ns_) return;
  next_counter_log_ns_ = now_ns + kCounterLogPeriodNs;
  const std::uint64_t dropped = anomaly_frames_dropped_.load(std::memory_order_relaxed);
  const std::uint64_t misses = control_misses_total_.load(std::memory_order_relaxed);
  if (dropped != logged_frames_dropped_)
    spdlog::info("anomaly task: {} frame(s) dropped while busy in the last {} s",
                 dropped - logged_frames_dropped_, kCounterLogPeriodNs / 1'000'000'000);
  if (misses != logged_control_misses_)
    spdlog::warn("control task: {} deadline miss(es) in the last {} s", misses - logged_control_misses_,
                 kCounterLogPeriodNs / 1'000'000'000);
  logged_frames_dropped_ = dropped;
  logged_control_misses_ = misses;
}

void Firmware::writeTransitions() {
  // Copied out under the lock, written (slow: the disk) outside it.
  std::array<MissionTransition, 16> pending;
  for (;;) {
    std::size_t n = 0;
    {
      const std::lock_guard<rtos::PiMutex> lock(mission_mutex_);
      while (n < pending.size() && transitions_logged_ < transitions_.size())
        pending[n++] = transitions_[transitions_logged_++];
    }
    if (n == 0) return;
    for (std::size_t i = 0; i < n; ++i) {
      const MissionTransition& t = pending[i];
      event_log_.transition(t);
      spdlog::info("{} -> {} ({}{}{})", toString(t.from), toString(t.to), toString(t.cause),
                   t.detail.view().empty() ? "" : ": ", t.detail.view());
    }
  }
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
  low_confidence_since_ns_.store(-1, std::memory_order_relaxed);
  localised_.store(true, std::memory_order_relaxed);
  new_pass_.store(true, std::memory_order_release);  // the anomaly task resets its own state
}

void Firmware::offerAnomalyFrame(const dsp::NavigationState& nav, const drivers::BaseOdometry& odometry,
                                 bool have_odometry) {
  if (!detector_ || colour_refs_.empty()) return;
  if (anomaly_input_.full.load(std::memory_order_acquire)) {
    anomaly_frames_dropped_.fetch_add(1, std::memory_order_relaxed);  // the task is busy: drop, never queue
    return;
  }
  frame_.image.copyTo(anomaly_input_.raw);  // same size: no allocation
  anomaly_input_.nav = nav;
  anomaly_input_.stamp_ns = frame_.capture_time_ns;
  anomaly_input_.sequence = frame_.sequence;
  anomaly_input_.has_pose = have_odometry;
  anomaly_input_.x_m = odometry.x_m;
  anomaly_input_.y_m = odometry.y_m;
  anomaly_input_.heading_rad = odometry.heading_rad;
  anomaly_input_.full.store(true, std::memory_order_release);
  if (anomaly_trigger_) anomaly_trigger_();
}

void Firmware::anomaly(std::int64_t now_ns) {
  if (!detector_) return;
  AnomalyInput& in = anomaly_input_;
  if (new_pass_.exchange(false, std::memory_order_acq_rel)) {
    for (std::size_t k = 0; k < targets_.size(); ++k) {
      targets_[k].tracker.reset(params_.anomaly.tracker.seed + k);
      targets_[k].gate.reset();
    }
    alarm_logic_->newPass();
    disagreement_matched_ = disagreement_other_ = -1;
    in.full.store(false, std::memory_order_release);  // a frame from the last pass
    return;
  }
  if (!in.full.load(std::memory_order_acquire)) return;
  // The route (loaded by the io task before PATROL is entered) is read only
  // once the state says PATROL or ALARM: that acquire is what orders it.
  const MissionState mission_state = state();
  if (mission_state != MissionState::kPatrol && mission_state != MissionState::kAlarm) {
    in.full.store(false, std::memory_order_release);
    return;
  }
  const int n = static_cast<int>(colour_refs_.size());
  const dsp::NavigationState& nav = in.nav;
  // The reference nearer to the estimate is the one compared (§4); the other
  // bracketing one is the second opinion for methods that use it.
  const bool front_nearer = nav.bracket_fraction >= 0.5;
  const int matched = front_nearer ? nav.bracket_front : nav.bracket_behind;
  int other = front_nearer ? nav.bracket_behind : nav.bracket_front;
  if (!route_ || matched < 0 || matched >= n) {
    in.full.store(false, std::memory_order_release);
    return;
  }
  if (other < 0 || other >= n) other = matched;
  anomaly_frontend_->apply(in.raw, anomaly_live_);
  // theta_delta is relative to the route's heading at the estimate; each
  // reference was taken at its own heading (algorithms.md §4), so each is
  // rolled by its own relative orientation.
  const double heading_here = route_->headingAt(nav.distance_m);
  const int w = anomaly_spec_.width;
  const int matched_shift =
      dsp::liveShiftColumns(nav.theta_delta_rad + heading_here - route_->referenceHeading(matched), w);
  const cv::Mat& matched_ref = colour_refs_[static_cast<std::size_t>(matched)];
  dsp::rollColumns(matched_ref, matched_shift, anomaly_ref_);
  other_is_matched_ = other == matched;
  if (other != matched) {
    const cv::Mat& other_ref = colour_refs_[static_cast<std::size_t>(other)];
    const int other_shift =
        dsp::liveShiftColumns(nav.theta_delta_rad + heading_here - route_->referenceHeading(other), w);
    dsp::rollColumns(other_ref, other_shift, anomaly_ref_other_);
    if (matched != disagreement_matched_ || other != disagreement_other_) {
      // A new pair (every 35 cm or so): one more of the method's passes,
      // the two references against each other, aligned as they are now.
      dsp::rollColumns(other_ref, other_shift - matched_shift, other_in_matched_azimuth_);
      detector_->referenceDisagreement(matched_ref, other_in_matched_azimuth_, pair_disagreement_);
      disagreement_matched_ = matched;
      disagreement_other_ = other;
    }
    if (!pair_disagreement_.empty())
      dsp::rollColumns(pair_disagreement_, matched_shift, anomaly_disagreement_);
    detector_->detectBracketedGiven(anomaly_live_, anomaly_ref_, anomaly_ref_other_,
                                    pair_disagreement_.empty() ? cv::Mat() : anomaly_disagreement_,
                                    anomaly_mask_);
  } else {
    detector_->detect(anomaly_live_, anomaly_ref_, anomaly_mask_);
  }
  // Paper §5: the particle filter on the mask, the gate for persistence; one
  // per target, each after the first on the mask less the columns of the
  // blobs that the ones before it hold (confirmed, or passing this frame).
  AnomalyStatus& st = anomaly_status_;
  st.stamp_ns = in.stamp_ns;
  st.frame_sequence = in.sequence;
  ++st.frames_processed;
  st.frames_dropped = anomaly_frames_dropped_.load(std::memory_order_relaxed);
  st.route_distance_m = nav.distance_m;
  st.reference = matched;
  st.anomaly_pixels = cv::countNonZero(anomaly_mask_);
  st.targets = static_cast<int>(targets_.size());
  const int window = params_.anomaly.tracker.window;
  std::optional<AlarmEvent> first_alarm;
  for (std::size_t k = 0; k < targets_.size(); ++k) {
    TrackTarget& target = targets_[k];
    const cv::Mat& mask = k == 0 ? anomaly_mask_ : target_mask_;
    const dsp::TrackEstimate& estimate = target.tracker.step(mask);
    target.gate.update(estimate);
    if (k == 0) {
      st.estimate = estimate;
      st.track_confirmed = target.gate.present();
    }
    st.target_estimates[k] = estimate;
    st.target_confirmed[k] = target.gate.present();
    TrackObservation observation{in.stamp_ns, in.sequence,           nav.distance_m,
                                 estimate,    target.gate.present(), target.gate.passes(estimate)};
    if (in.has_pose && observation.passing) {
      // The blob's foot on the floor, seen from the camera's height, in the
      // direction of the estimate's azimuth (to the left of the robot's heading).
      const AlarmParams& ap = params_.anomaly.alarm;
      const double foot_elevation = anomaly_spec_.elevationDeg(footRow(mask, estimate, window));
      const double range = footRange(foot_elevation, ap);
      const double bearing =
          in.heading_rad + anomaly_spec_.azimuthDeg(estimate.x_px) * (3.14159265358979323846 / 180.0);
      observation.has_position = true;
      observation.range_m = range;
      observation.bearing_rad = bearing;
      observation.x_m = in.x_m + range * std::cos(bearing);
      observation.y_m = in.y_m + range * std::sin(bearing);
      observation.height_m =
          objectHeight(anomaly_spec_.elevationDeg(topRow(mask, estimate, window)), range, ap);
    }
    st.target_height_m[k] = observation.height_m;
    if (const auto alarm = alarm_logic_->update(observation, static_cast<int>(k))) {
      if (!queueAlarm(*alarm, target.tracker)) ++alarms_dropped_;  // it still fires, its snapshot is lost
      if (!first_alarm) first_alarm = alarm;
    }
    if (k + 1 == targets_.size()) continue;
    if (k == 0) anomaly_mask_.copyTo(target_mask_);  // the next filters' mask
    if (target.gate.present() || observation.passing)
      clearBlobColumns(target_mask_, estimate, window, target_mask_.cols / 4);
  }
  in.full.store(false, std::memory_order_release);
  if (!first_alarm) return;
  st.alarms = alarm_logic_->alarmsRaised();
  const AlarmEvent& alarm = *first_alarm;
  MissionDetail why;
  std::snprintf(why.text.data(), why.text.size(),
                "alarm %u (%.*s): azimuth %.0f deg, elevation %.0f deg, at %.2f m", alarm.id,
                static_cast<int>(alarm.methodName().size()), alarm.methodName().data(), alarm.azimuth_deg,
                alarm.elevation_deg, alarm.route_distance_m);
  transition(MissionInput::kAnomalyAlarm, now_ns, why);
}

bool Firmware::queueAlarm(const AlarmEvent& alarm, const dsp::ParticleTracker& tracker) {
  const std::size_t filled = alarm_filled_.load(std::memory_order_relaxed);
  if (filled - alarm_written_.load(std::memory_order_acquire) == kAlarmSlots) return false;  // io is behind
  AlarmSlot& slot = alarm_slots_[filled % kAlarmSlots];
  slot.event = alarm;
  anomaly_live_.copyTo(slot.live);
  anomaly_ref_.copyTo(slot.reference);
  anomaly_mask_.copyTo(slot.mask);
  slot.particles_x.assign(tracker.xs().begin(), tracker.xs().end());
  slot.particles_y.assign(tracker.ys().begin(), tracker.ys().end());
  alarm_filled_.store(filled + 1, std::memory_order_release);
  return true;
}

// ---------------------------------------------------------------------------
// io: alarm snapshots, the event log, lamps and siren

void Firmware::writeAlarms() {
  std::size_t done = alarm_written_.load(std::memory_order_relaxed);
  while (done != alarm_filled_.load(std::memory_order_acquire)) {
    AlarmSlot& slot = alarm_slots_[done % kAlarmSlots];
    const AlarmEvent& e = slot.event;
    if (event_log_.enabled()) {
      char stem[32];
      std::snprintf(stem, sizeof stem, "alarm_%04u.png", e.id);
      const cv::Mat sheet = composeAlarmSnapshot(slot.live, slot.reference, slot.mask, slot.particles_x,
                                                 slot.particles_y, e, params_.anomaly.tracker.window);
      const auto written = writeImage(params_.events_dir / stem, sheet);
      // The transition to ALARM goes first in the log, then the alarm.
      writeTransitions();
      event_log_.alarm(e, written ? std::string_view(stem) : std::string_view());
    }
    alarms_.push_back(e);
    alarm_written_.store(++done, std::memory_order_release);
  }
}

void Firmware::driveOutputs(std::int64_t now_ns) {
  if (devices_.outputs == nullptr) return;
  const MissionState s = state();
  // ALARM: lamp and siren until the reset button. SAFE_STOP: the fault lamp
  // blinks at 1 Hz. Everything else: off.
  // A refused patrol: the fault lamp flickers at 4 Hz for 2 s (the reason is
  // in the event log).
  const bool blink_on = (now_ns / 500'000'000) % 2 == 0;
  const bool flicker_on = (now_ns / 125'000'000) % 2 == 0;
  const bool refused = now_ns < refusal_blink_until_ns_;
  devices_.outputs->set(drivers::GpioOutput::kAlarmLamp, s == MissionState::kAlarm, now_ns);
  devices_.outputs->set(drivers::GpioOutput::kSiren, s == MissionState::kAlarm, now_ns);
  devices_.outputs->set(drivers::GpioOutput::kFaultLamp,
                        (s == MissionState::kSafeStop && blink_on) || (refused && flicker_on), now_ns);
}

}  // namespace vigil::app
