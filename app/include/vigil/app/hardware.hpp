#pragma once
// The robot's own devices behind the firmware's interfaces, made from the
// robot file for `vigil run` on real hardware: the camera ([camera] replay |
// v4l2 | video, app::makeCamera), the base ([base] pioneer: PioneerBase on
// the serial port; agilex: AgilexCanBase on SocketCAN), the gamepad
// ([joystick] evdev | none) and the GPIO lines ([gpio] gpiod | none).
//
// Lifecycle (drivers/lifecycle.hpp): create() configures every device and
// activates it, as SimHardware does for the simulated ones: the firmware
// only sends, reads and services them (the io task calls the base's and the
// pad's service(); GpiodBackend drains its edges in nextPress()). A Pioneer
// handshake blocks create() for its bounded time (docs/drivers-serial.md),
// before any task runs. stop() (also the destructor) is the ordered end,
// after the firmware's tasks have stopped: base deactivated (motors off),
// the Pioneer's STOP + CLOSE, outputs off, pad released.
//
// Errors are one line naming the device, the configuration key and the
// driver's step, e.g. "[base] backend = "pioneer", device /dev/ttyUSB0:
// ...".
#include <memory>
#include <string>
#include <vector>

#include "vigil/app/firmware.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/drivers/camera.hpp"
#include "vigil/drivers/hw/agilex_can_base.hpp"
#include "vigil/drivers/hw/evdev_joystick.hpp"
#include "vigil/drivers/hw/gpiod_backend.hpp"
#include "vigil/drivers/hw/pioneer_base.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::app {

class HardwareDevices {
 public:
  // Fails unless the configuration's base is a real one (RobotConfig::
  // realBase()), its camera is not "sim", its joystick is "evdev" or "none"
  // and its gpio is "gpiod" or "none" (the simulated devices belong to
  // SimHardware). `clock` must outlive it. Lines for the log (a camera
  // format mismatch) go to `warnings` when given.
  static Expected<std::unique_ptr<HardwareDevices>> create(const RobotConfig& config,
                                                           const rtos::Clock& clock,
                                                           std::vector<std::string>* warnings = nullptr);
  ~HardwareDevices();
  HardwareDevices(const HardwareDevices&) = delete;
  HardwareDevices& operator=(const HardwareDevices&) = delete;

  // The devices the firmware is created with (joystick and GPIO null for
  // backend = "none").
  FirmwareDevices devices();
  // The ordered end (idempotent); call after the firmware's tasks stopped.
  void stop();

  // For the log and tests.
  std::string describe() const;
  drivers::BaseDriver& base() { return *base_; }
  drivers::hw::PioneerBase* pioneer() { return pioneer_.get(); }
  drivers::hw::AgilexCanBase* agilex() { return agilex_.get(); }
  drivers::hw::EvdevJoystick* joystick() { return joystick_.get(); }
  drivers::hw::GpiodBackend* gpio() { return gpio_.get(); }

 private:
  HardwareDevices() = default;

  std::unique_ptr<drivers::Camera> camera_;
  std::unique_ptr<drivers::hw::PioneerBase> pioneer_;
  std::unique_ptr<drivers::hw::AgilexCanBase> agilex_;
  drivers::BaseDriver* base_ = nullptr;
  std::unique_ptr<drivers::hw::EvdevJoystick> joystick_;
  std::unique_ptr<drivers::hw::GpiodBackend> gpio_;
  std::vector<std::string> names_;  // describe()
  bool stopped_ = false;
};

// Why `config` cannot run on HardwareDevices ("" when it can): a mix of
// simulated and real devices, named by their keys.
std::string hardwareMismatch(const RobotConfig& config);

}  // namespace vigil::app
