#include "vigil/drivers/gpio.hpp"

namespace vigil::drivers {

const char* toString(GpioOutput line) {
  switch (line) {
    case GpioOutput::kAlarmLamp:
      return "alarm_lamp";
    case GpioOutput::kFaultLamp:
      return "fault_lamp";
    case GpioOutput::kSiren:
      return "siren";
  }
  return "?";
}

}  // namespace vigil::drivers
