#include "vigil/app/firmware.hpp"

#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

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
  return std::unique_ptr<Firmware>(new Firmware(params, devices, std::move(*unwarper)));
}

Firmware::Firmware(const FirmwareParams& params, const FirmwareDevices& devices, dsp::Unwarper unwarper)
    : params_(params),
      devices_(devices),
      unwarper_(std::move(unwarper)),
      mission_(params.mission),
      selector_(params.selector) {
  transitions_.reserve(1024);
  teach_frontend_.emplace(unwarper_.mapX(), unwarper_.mapY(), unwarper_.inputSize(),
                          params_.navigator.frame_channels);
  const dsp::PanoramaSpec& spec = unwarper_.spec();
  for (TeachSlot& slot : teach_slots_) {
    slot.images[0].create(spec.height, spec.width, CV_8UC1);
    slot.images[1].create(spec.height, spec.width, CV_8UC3);
  }
  frame_.image.create(params_.camera.image_height, params_.camera.image_width, CV_8UC3);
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
  teach_frontend_->apply(frame_.image, slot.images[1]);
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
    if (mission_.state() == MissionState::kPatrol) navigator_->reset();  // looping: from the start again
    return;
  }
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
      before != MissionState::kAlarm)
    navigator_->reset();
}

void Firmware::startTeach(std::int64_t now_ns) {
  RouteHeaderInfo info;
  const dsp::PanoramaSpec& spec = unwarper_.spec();
  info.images.push_back({"nav_grey", spec.width, spec.height, CV_8UC1});
  info.images.push_back({"anomaly_colour", spec.width, spec.height, CV_8UC3});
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
  spectra_.spectra().assign(reader->count(), {});
  std::vector<cv::Mat> loaded;
  for (std::size_t i = 0; i < reader->count(); ++i) {
    if (auto r = reader->loadImages(i, loaded); !r) return makeError(r.error().message);
    navigator_->computeReferenceSpectrum(loaded[0], spectra_.spectra()[i]);
  }
  return {};
}

}  // namespace vigil::app
