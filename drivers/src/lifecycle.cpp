#include "vigil/drivers/lifecycle.hpp"

#include <string>

namespace vigil::drivers {

const char* toString(LifecycleState state) {
  switch (state) {
    case LifecycleState::kUnconfigured:
      return "unconfigured";
    case LifecycleState::kInactive:
      return "inactive";
    case LifecycleState::kActive:
      return "active";
  }
  return "unknown";
}

namespace {
Error wrongState(const char* device, const char* transition, LifecycleState state) {
  return makeError(std::string(device) + ": cannot " + transition + " while " + toString(state));
}
}  // namespace

// configure() from INACTIVE re-configures (reset); from ACTIVE the device
// must be stopped first so that nothing moves while it is reset.
Expected<void> Lifecycle::checkConfigure(const char* device) const {
  if (state_ == LifecycleState::kActive) return wrongState(device, "configure", state_);
  return {};
}

Expected<void> Lifecycle::checkActivate(const char* device) const {
  if (state_ != LifecycleState::kInactive) return wrongState(device, "activate", state_);
  return {};
}

Expected<void> Lifecycle::checkDeactivate(const char* device) const {
  if (state_ != LifecycleState::kActive) return wrongState(device, "deactivate", state_);
  return {};
}

}  // namespace vigil::drivers
