#include "vigil/drivers/base.hpp"

namespace vigil::drivers {

const char* toString(BaseFailure kind) {
  switch (kind) {
    case BaseFailure::kCommandRejected:
      return "command rejected";
    case BaseFailure::kQueueFull:
      return "command queue full";
    case BaseFailure::kStaleCommand:
      return "stale command";
    case BaseFailure::kWatchdogStop:
      return "watchdog stop";
    case BaseFailure::kEstop:
      return "e-stop";
    case BaseFailure::kStall:
      return "stall";
    case BaseFailure::kLinkTimeout:
      return "link timeout";
    case BaseFailure::kProtocolError:
      return "protocol error";
    case BaseFailure::kCount:
      break;
  }
  return "unknown";
}

}  // namespace vigil::drivers
