#pragma once
// Driver lifecycle, as in ros2_control's hardware interfaces:
//   UNCONFIGURED --configure()--> INACTIVE --activate()--> ACTIVE
//   ACTIVE --deactivate()--> INACTIVE
// INACTIVE: device opened and checked, outputs safe (motors off).
// ACTIVE: the device acts on commands; a base can move.
// A transition that fails leaves the state where it was and says why.
#include <cstdint>

#include "vigil/dsp/expected.hpp"

namespace vigil::drivers {

enum class LifecycleState : std::uint8_t { kUnconfigured, kInactive, kActive };

const char* toString(LifecycleState state);

// The transition rules, shared by the backends so that all of them refuse
// the same wrong calls with the same words. `device` names the backend in
// the error line.
class Lifecycle {
 public:
  LifecycleState state() const { return state_; }
  bool active() const { return state_ == LifecycleState::kActive; }
  // Each checks that the transition is allowed from the current state; the
  // caller does its work and then calls the matching commit.
  Expected<void> checkConfigure(const char* device) const;
  Expected<void> checkActivate(const char* device) const;
  Expected<void> checkDeactivate(const char* device) const;
  void commit(LifecycleState reached) { state_ = reached; }

 private:
  LifecycleState state_ = LifecycleState::kUnconfigured;
};

}  // namespace vigil::drivers
