#include "vigil/drivers/sim/sim_skid_steer_base.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace vigil::drivers::sim {

namespace {
constexpr const char* kDevice = "sim base";
constexpr double kNsPerS = 1e9;

std::int64_t toNs(double seconds) {
  return static_cast<std::int64_t>(std::llround(seconds * kNsPerS));
}

// One controller cycle of the ARCOS-style ramp: towards `target`, speeding
// up by at most accel*dt and slowing down by at most decel*dt.
double ramp(double current, double target, double accel, double decel, double dt_s) {
  const bool speeding_up =
      std::abs(target) > std::abs(current) && (current == 0.0 || (current > 0.0) == (target > 0.0));
  const double max_change = (speeding_up ? accel : decel) * dt_s;
  return current + std::clamp(target - current, -max_change, max_change);
}

bool positive(double v) {
  return std::isfinite(v) && v > 0.0;
}
bool nonNegative(double v) {
  return std::isfinite(v) && v >= 0.0;
}
}  // namespace

SimSkidSteerParams SimSkidSteerParams::ideal() {
  SimSkidSteerParams p;
  p.track_error = 0.0;
  p.encoder_scale = 1.0;
  p.wheel_noise_m_per_sqrt_m = 0.0;
  p.slip_rate_per_m = 0.0;
  return p;
}

SimSkidSteerBase::SimSkidSteerBase(const SimSkidSteerParams& params, const rtos::Clock& clock)
    : params_(params), clock_(&clock), watchdog_(params.command_timeout_ns), rng_(params.seed) {}

Expected<void> SimSkidSteerBase::configure() {
  if (auto ok = lifecycle_.checkConfigure(kDevice); !ok) return ok;
  const auto bad = [](const char* what) { return makeError(std::string(kDevice) + ": " + what); };
  const SimSkidSteerParams& p = params_;
  if (!positive(p.wheel_separation_m)) return bad("wheel_separation_m must be > 0");
  if (!(std::isfinite(p.skid_track_factor) && p.skid_track_factor >= 1.0))
    return bad("skid_track_factor must be >= 1 (skid steer never turns tighter than its wheels)");
  if (!(std::isfinite(p.track_error) && std::abs(p.track_error) < 0.5))
    return bad("track_error must be in (-0.5, 0.5)");
  if (!positive(p.max_linear_mps) || !positive(p.max_angular_radps) || !positive(p.max_wheel_mps))
    return bad("speed limits must be > 0");
  if (!positive(p.linear_accel_mps2) || !positive(p.linear_decel_mps2) || !positive(p.angular_accel_radps2) ||
      !positive(p.angular_decel_radps2))
    return bad("acceleration limits must be > 0");
  if (!nonNegative(p.control_latency_s) || p.control_latency_s > 1.0)
    return bad("control_latency_s must be in [0, 1]");
  if (p.command_timeout_ns <= 0) return bad("command_timeout_ns must be > 0");
  if (!nonNegative(p.odometry_period_s)) return bad("odometry_period_s must be >= 0");
  if (!(std::isfinite(p.encoder_scale) && p.encoder_scale > 0.5 && p.encoder_scale < 2.0))
    return bad("encoder_scale must be in (0.5, 2)");
  if (!nonNegative(p.wheel_noise_m_per_sqrt_m)) return bad("wheel_noise_m_per_sqrt_m must be >= 0");
  if (!nonNegative(p.slip_rate_per_m)) return bad("slip_rate_per_m must be >= 0");
  if (!(std::isfinite(p.slip_fraction) && p.slip_fraction >= 0.0 && p.slip_fraction <= 1.0))
    return bad("slip_fraction must be in [0, 1]");
  if (!nonNegative(p.slip_length_m)) return bad("slip_length_m must be >= 0");

  watchdog_ = CommandWatchdog(p.command_timeout_ns);
  health_ = BaseHealth{};
  ring_head_ = 0;
  ring_size_ = 0;
  setpoint_linear_mps_ = setpoint_angular_radps_ = 0.0;
  ramp_linear_mps_ = ramp_angular_radps_ = 0.0;
  motors_enabled_ = false;
  watchdog_stopped_ = false;
  true_pose_ = p.start_pose;
  true_linear_mps_ = true_angular_radps_ = true_distance_m_ = 0.0;
  odometry_ = BaseOdometry{};
  odometry_.stamp_ns = clock_->now();
  report_ = odometry_;
  have_report_ = false;
  next_report_ns_ = clock_->now();
  rng_.seed(p.seed);
  gauss_.reset();
  uniform_.reset();
  slip_remaining_m_ = 0.0;
  slip_events_ = 0;
  lifecycle_.commit(LifecycleState::kInactive);
  return {};
}

Expected<void> SimSkidSteerBase::activate() {
  if (auto ok = lifecycle_.checkActivate(kDevice); !ok) return ok;
  if (estop_)
    return makeError(std::string(kDevice) + ": cannot enable the motors while the e-stop is pressed");
  motors_enabled_ = true;
  watchdog_.reset();
  watchdog_stopped_ = false;
  lifecycle_.commit(LifecycleState::kActive);
  return {};
}

Expected<void> SimSkidSteerBase::deactivate() {
  if (auto ok = lifecycle_.checkDeactivate(kDevice); !ok) return ok;
  // Motors off: the geared wheels stop the robot at once; queued commands are void.
  motors_enabled_ = false;
  ring_size_ = 0;
  setpoint_linear_mps_ = setpoint_angular_radps_ = 0.0;
  ramp_linear_mps_ = ramp_angular_radps_ = 0.0;
  watchdog_stopped_ = false;
  lifecycle_.commit(LifecycleState::kInactive);
  return {};
}

bool SimSkidSteerBase::send(const BaseCommand& command) {
  if (!lifecycle_.active() || !std::isfinite(command.linear_mps) || !std::isfinite(command.angular_radps)) {
    count(BaseFailure::kCommandRejected);
    return false;
  }
  const std::int64_t now = clock_->now();
  if (now - command.stamp_ns > params_.command_timeout_ns) {
    count(BaseFailure::kStaleCommand);
    return false;
  }
  if (ring_size_ == ring_.size()) {
    count(BaseFailure::kQueueFull);
    return false;
  }
  ring_[(ring_head_ + ring_size_) % ring_.size()] =
      Pending{now + toNs(params_.control_latency_s),
              std::clamp(command.linear_mps, -params_.max_linear_mps, params_.max_linear_mps),
              std::clamp(command.angular_radps, -params_.max_angular_radps, params_.max_angular_radps)};
  ++ring_size_;
  return true;
}

void SimSkidSteerBase::applyDueCommands(std::int64_t now_ns) {
  while (ring_size_ > 0 && ring_[ring_head_].due_ns <= now_ns) {
    const Pending& p = ring_[ring_head_];
    setpoint_linear_mps_ = p.linear_mps;
    setpoint_angular_radps_ = p.angular_radps;
    watchdog_.feed(p.due_ns);
    watchdog_stopped_ = false;
    ring_head_ = (ring_head_ + 1) % ring_.size();
    --ring_size_;
  }
}

void SimSkidSteerBase::setEstop(bool pressed) {
  if (pressed && !estop_) {
    count(BaseFailure::kEstop);
    motors_enabled_ = false;
    ramp_linear_mps_ = ramp_angular_radps_ = 0.0;
  }
  estop_ = pressed;
}

void SimSkidSteerBase::carryTo(const Pose2D& pose) {
  true_pose_ = pose;
  true_linear_mps_ = 0.0;
  true_angular_radps_ = 0.0;
  ramp_linear_mps_ = 0.0;
  ramp_angular_radps_ = 0.0;
}

void SimSkidSteerBase::setStalled(bool stalled) {
  if (stalled && !stalled_) count(BaseFailure::kStall);
  stalled_ = stalled;
}

void SimSkidSteerBase::step(double dt_s) {
  if (lifecycle_.state() == LifecycleState::kUnconfigured || !(dt_s > 0.0)) return;
  const std::int64_t now = clock_->now();
  const SimSkidSteerParams& p = params_;

  // Controller: delayed set-point, watchdog, limits.
  applyDueCommands(now);
  double target_v = setpoint_linear_mps_;
  double target_w = setpoint_angular_radps_;
  if (watchdog_.expired(now)) {
    if (!watchdog_stopped_ && lifecycle_.active() && watchdog_.fed()) count(BaseFailure::kWatchdogStop);
    watchdog_stopped_ = watchdog_.fed();
    target_v = target_w = 0.0;
  }
  if (!motors_enabled_ || estop_) target_v = target_w = 0.0;
  ramp_linear_mps_ = ramp(ramp_linear_mps_, target_v, p.linear_accel_mps2, p.linear_decel_mps2, dt_s);
  ramp_angular_radps_ =
      ramp(ramp_angular_radps_, target_w, p.angular_accel_radps2, p.angular_decel_radps2, dt_s);
  if (!motors_enabled_ || estop_ || stalled_) ramp_linear_mps_ = ramp_angular_radps_ = 0.0;

  // Wheel speeds as the encoders count them, from the believed track.
  const double half_believed = 0.5 * p.believedTrackM();
  double left_mps = ramp_linear_mps_ - ramp_angular_radps_ * half_believed;
  double right_mps = ramp_linear_mps_ + ramp_angular_radps_ * half_believed;
  const double fastest = std::max(std::abs(left_mps), std::abs(right_mps));
  if (fastest > p.max_wheel_mps) {  // keeps the curvature
    left_mps *= p.max_wheel_mps / fastest;
    right_mps *= p.max_wheel_mps / fastest;
  }
  const double left_enc_m = left_mps * dt_s;
  const double right_enc_m = right_mps * dt_s;

  // Slip: onsets per metre of wheel travel; one event lasts slip_length_m.
  // The random draws happen every step so the stream does not depend on speed.
  const double travel_m = 0.5 * (std::abs(left_enc_m) + std::abs(right_enc_m));
  const double onset = uniform_(rng_);
  const double side = uniform_(rng_);
  if (slip_remaining_m_ > 0.0) {
    slip_remaining_m_ -= travel_m;
  } else if (travel_m > 0.0 && onset < p.slip_rate_per_m * travel_m) {
    slip_remaining_m_ = p.slip_length_m;
    slip_left_ = side < 0.5;
    ++slip_events_;
  }
  const bool slip_now = slip_remaining_m_ > 0.0;
  const double left_slip = slip_now && slip_left_ ? 1.0 - p.slip_fraction : 1.0;
  const double right_slip = slip_now && !slip_left_ ? 1.0 - p.slip_fraction : 1.0;

  // Truth: what the ground does with those wheel turns.
  const double left_true_m = left_enc_m / p.encoder_scale * left_slip;
  const double right_true_m = right_enc_m / p.encoder_scale * right_slip;
  const double ds_true = 0.5 * (left_true_m + right_true_m);
  const double dth_true = (right_true_m - left_true_m) / p.trueTrackM();
  const double mid_heading = true_pose_.heading_rad + 0.5 * dth_true;
  true_pose_.x_m += ds_true * std::cos(mid_heading);
  true_pose_.y_m += ds_true * std::sin(mid_heading);
  true_pose_.heading_rad += dth_true;
  true_linear_mps_ = ds_true / dt_s;
  true_angular_radps_ = dth_true / dt_s;
  true_distance_m_ += std::abs(ds_true);

  // Odometry: encoder distances plus noise whose variance grows with distance.
  const double left_noise = p.wheel_noise_m_per_sqrt_m * std::sqrt(std::abs(left_enc_m)) * gauss_(rng_);
  const double right_noise = p.wheel_noise_m_per_sqrt_m * std::sqrt(std::abs(right_enc_m)) * gauss_(rng_);
  const double left_odo_m = left_enc_m + left_noise;
  const double right_odo_m = right_enc_m + right_noise;
  const double ds_odo = 0.5 * (left_odo_m + right_odo_m);
  const double dth_odo = (right_odo_m - left_odo_m) / p.believedTrackM();
  const double mid_odo = odometry_.heading_rad + 0.5 * dth_odo;
  odometry_.x_m += ds_odo * std::cos(mid_odo);
  odometry_.y_m += ds_odo * std::sin(mid_odo);
  odometry_.heading_rad += dth_odo;
  odometry_.distance_m += std::abs(ds_odo);
  odometry_.linear_mps = ds_odo / dt_s;
  odometry_.angular_radps = dth_odo / dt_s;
  publish(now);
}

void SimSkidSteerBase::publish(std::int64_t now_ns) {
  odometry_.stamp_ns = now_ns;
  odometry_.motors_enabled = motors_enabled_ && !estop_;
  odometry_.stalled = stalled_;
  odometry_.estop = estop_;
  if (now_ns < next_report_ns_) return;
  report_ = odometry_;
  have_report_ = true;
  const std::int64_t period = toNs(params_.odometry_period_s);
  if (period <= 0) return;
  while (next_report_ns_ <= now_ns) next_report_ns_ += period;
}

bool SimSkidSteerBase::latestOdometry(BaseOdometry& odometry) const {
  if (!have_report_) return false;
  odometry = report_;
  return true;
}

BaseHealth SimSkidSteerBase::health() const {
  BaseHealth h = health_;
  if (lifecycle_.state() == LifecycleState::kUnconfigured)
    h.level = HealthLevel::kFailed;
  else if (estop_ || stalled_ || watchdog_stopped_)
    h.level = HealthLevel::kDegraded;
  else
    h.level = HealthLevel::kOk;
  return h;
}

}  // namespace vigil::drivers::sim
