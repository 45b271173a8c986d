#include "vigil/app/mission.hpp"

#include <algorithm>

namespace vigil::app {

std::string_view toString(MissionState state) {
  switch (state) {
    case MissionState::kIdle:
      return "IDLE";
    case MissionState::kTeach:
      return "TEACH";
    case MissionState::kPatrol:
      return "PATROL";
    case MissionState::kAlarm:
      return "ALARM";
    case MissionState::kSafeStop:
      return "SAFE_STOP";
  }
  return "?";
}

std::string_view toString(MissionInput input) {
  switch (input) {
    case MissionInput::kTeachButton:
      return "teach button";
    case MissionInput::kPatrolButton:
      return "patrol button";
    case MissionInput::kResetButton:
      return "reset button";
    case MissionInput::kRouteSaved:
      return "route saved";
    case MissionInput::kRouteSaveFailed:
      return "route save failed";
    case MissionInput::kEndOfRoute:
      return "end of route";
    case MissionInput::kAnomalyAlarm:
      return "anomaly alarm";
    case MissionInput::kFault:
      return "fault";
    case MissionInput::kFaultCleared:
      return "fault cleared";
  }
  return "?";
}

MissionDetail MissionDetail::of(std::string_view s) {
  MissionDetail d;
  const std::size_t n = std::min(s.size(), d.text.size() - 1);
  std::copy_n(s.data(), n, d.text.data());
  d.text[n] = '\0';
  return d;
}

std::string_view MissionDetail::view() const {
  return {text.data(), static_cast<std::size_t>(std::find(text.begin(), text.end(), '\0') - text.begin())};
}

std::optional<MissionTransition> MissionStateMachine::handle(MissionInput input, std::int64_t now_ns,
                                                             bool route_valid, MissionDetail detail) {
  const MissionState from = state_;
  std::optional<MissionState> to;
  const bool button = input == MissionInput::kTeachButton || input == MissionInput::kPatrolButton ||
                      input == MissionInput::kResetButton;
  if (button && state_ == MissionState::kSafeStop) {
    // Any button leaves SAFE_STOP, but only once its cause is gone. The
    // patrol button resumes an interrupted patrol; everything else is IDLE.
    if (fault_active_) return std::nullopt;
    const bool resume = input == MissionInput::kPatrolButton && route_valid &&
                        (interrupted_ == MissionState::kPatrol || interrupted_ == MissionState::kAlarm);
    state_ = resume ? MissionState::kPatrol : MissionState::kIdle;
    return MissionTransition{now_ns, from, state_, input, detail};
  }
  switch (input) {
    case MissionInput::kFault:
      fault_active_ = true;
      if (state_ != MissionState::kSafeStop) {
        interrupted_ = state_;
        to = MissionState::kSafeStop;
      }
      break;
    case MissionInput::kFaultCleared:
      fault_active_ = false;  // SAFE_STOP is left only by a button press afterwards
      break;
    case MissionInput::kTeachButton:
      if (state_ == MissionState::kIdle) to = MissionState::kTeach;
      // Leaving TEACH waits for the route store (kRouteSaved / kRouteSaveFailed):
      // the route must be on disk before the robot is IDLE with it.
      break;
    case MissionInput::kRouteSaved:
    case MissionInput::kRouteSaveFailed:
      if (state_ == MissionState::kTeach) to = MissionState::kIdle;
      break;
    case MissionInput::kPatrolButton:
      if (state_ == MissionState::kIdle) {
        if (route_valid) {
          refused_ = {};
          to = MissionState::kPatrol;
        } else {
          refused_ = detail.view().empty() ? MissionDetail::of("no valid route") : detail;
        }
      }
      break;
    case MissionInput::kEndOfRoute:
      if (state_ == MissionState::kPatrol || state_ == MissionState::kAlarm)
        to = options_.loop_patrol ? MissionState::kPatrol : MissionState::kIdle;
      break;
    case MissionInput::kAnomalyAlarm:
      if (state_ == MissionState::kPatrol) to = MissionState::kAlarm;
      break;
    case MissionInput::kResetButton:
      if (state_ == MissionState::kAlarm) to = MissionState::kPatrol;
      break;
  }
  if (!to) return std::nullopt;
  state_ = *to;
  return MissionTransition{now_ns, from, *to, input, detail};
}

}  // namespace vigil::app
