#pragma once
// The mission state machine (docs/architecture.md "Mission state machine"):
//
//   IDLE --teach button--> TEACH --teach button--> IDLE (route saved)
//   IDLE --patrol button, valid route--> PATROL --end of route--> IDLE (or PATROL again: loop)
//   PATROL --persistent anomaly--> ALARM --reset button--> PATROL
//   any --fault--> SAFE_STOP --button, once the cause is gone--> IDLE
//   SAFE_STOP out of PATROL / ALARM --patrol button, cause gone--> PATROL
//     (resumes the pass where it stopped: the localiser kept its estimate)
//
// Pure logic: inputs in, transitions out, each with its cause, as plain
// fixed-size messages (for the event log, the operator console, telemetry).
// The tasks act on the new state; this class does nothing itself.
#include <array>
#include <cstdint>
#include <optional>
#include <string_view>
#include <type_traits>

namespace vigil::app {

enum class MissionState : std::uint8_t { kIdle, kTeach, kPatrol, kAlarm, kSafeStop };

enum class MissionInput : std::uint8_t {
  kTeachButton,
  kPatrolButton,
  kResetButton,
  kRouteSaved,       // the route store committed the taught route
  kRouteSaveFailed,  // ... or could not (reason in the detail)
  kEndOfRoute,
  kAnomalyAlarm,  // a persistent track
  kFault,         // a safety condition (reason in the detail)
  kFaultCleared,  // every fault condition is gone
};

std::string_view toString(MissionState state);
std::string_view toString(MissionInput input);

// A short reason, copied in (no allocation): "camera silent 212 ms".
struct MissionDetail {
  std::array<char, 256> text{};
  static MissionDetail of(std::string_view s);
  std::string_view view() const;
};

struct MissionTransition {
  std::int64_t stamp_ns = 0;
  MissionState from = MissionState::kIdle;
  MissionState to = MissionState::kIdle;
  MissionInput cause = MissionInput::kTeachButton;
  MissionDetail detail;
};
static_assert(std::is_trivially_copyable_v<MissionTransition>);

struct MissionOptions {
  bool loop_patrol = false;    // end of route: patrol again from the start instead of IDLE
  bool hold_in_alarm = false;  // informs the tasks: stop the base in ALARM instead of patrolling on
};

class MissionStateMachine {
 public:
  explicit MissionStateMachine(MissionOptions options = {}) : options_(options) {}

  // `route_valid` is asked only for the patrol button: PATROL refuses to
  // start without a valid route (the refusal is reported, see refused()).
  // Returns the transition taken, or nothing when the input does not apply
  // in the current state.
  std::optional<MissionTransition> handle(MissionInput input, std::int64_t now_ns, bool route_valid,
                                          MissionDetail detail = {});

  MissionState state() const { return state_; }
  bool faultActive() const { return fault_active_; }
  // The state a fault interrupted (meaningful in SAFE_STOP).
  MissionState interrupted() const { return interrupted_; }
  const MissionOptions& options() const { return options_; }
  // Why the last patrol button was refused (empty if it was not).
  std::string_view refused() const { return refused_.view(); }

 private:
  MissionOptions options_;
  MissionState state_ = MissionState::kIdle;
  bool fault_active_ = false;
  MissionState interrupted_ = MissionState::kIdle;
  MissionDetail refused_;
};

}  // namespace vigil::app
