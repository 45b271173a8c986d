#include "vigil/app/hardware.hpp"

#include <utility>

#include "vigil/app/camera_factory.hpp"

namespace vigil::app {

namespace {

std::string quoted(const std::string& s) {
  return "\"" + s + "\"";
}

}  // namespace

std::string hardwareMismatch(const RobotConfig& c) {
  if (!c.realBase())
    return "[base] backend = " + quoted(c.base.backend) + " is simulated: the robot's devices need " +
           "backend = \"pioneer\" or \"agilex\"";
  if (c.camera.backend == "sim")
    return "[base] backend = " + quoted(c.base.backend) +
           " drives a real base, which needs a real camera: [camera] backend = \"v4l2\", \"video\" or "
           "\"replay\" (not \"sim\": the simulated world's camera has no world behind a real base)";
  if (c.joystick.backend != "evdev" && c.joystick.backend != "none")
    return "[joystick] backend = " + quoted(c.joystick.backend) +
           " is simulated: with [base] backend = " + quoted(c.base.backend) + " use \"evdev\" or \"none\"";
  if (c.gpio.backend != "gpiod" && c.gpio.backend != "none")
    return "[gpio] backend = " + quoted(c.gpio.backend) +
           " is simulated: with [base] backend = " + quoted(c.base.backend) + " use \"gpiod\" or \"none\"";
  return {};
}

Expected<std::unique_ptr<HardwareDevices>> HardwareDevices::create(const RobotConfig& config,
                                                                   const rtos::Clock& clock,
                                                                   std::vector<std::string>* warnings) {
  if (const std::string why = hardwareMismatch(config); !why.empty()) return makeError(why);
  std::unique_ptr<HardwareDevices> hw(new HardwareDevices());

  // The camera first: its capture thread fills while the base handshakes.
  auto camera = makeCamera(config, clock, warnings);
  if (!camera) {
    // makeCamera() names the file, the backend and the device already; the
    // caller puts the file in front of every device's error.
    std::string message = camera.error().message;
    if (const std::string file = config.source.string() + ": "; message.rfind(file, 0) == 0)
      message.erase(0, file.size());
    return makeError(message);
  }
  hw->camera_ = std::move(*camera);
  hw->names_.push_back("camera: " + hw->camera_->describe());

  // The base: configured (the Pioneer's handshake, the AgileX's 0x421) and
  // activated here: the firmware never changes a device's lifecycle.
  std::string base_what;
  if (config.base.backend == "pioneer") {
    base_what = "[base] backend = \"pioneer\", device " + config.pioneer.device;
    hw->pioneer_ = std::make_unique<drivers::hw::PioneerBase>(config.pioneer, clock);
    hw->base_ = hw->pioneer_.get();
  } else {
    base_what = "[base] backend = \"agilex\", interface " + config.agilex.interface;
    hw->agilex_ = std::make_unique<drivers::hw::AgilexCanBase>(config.agilex, clock);
    hw->base_ = hw->agilex_.get();
  }
  if (auto r = hw->base_->configure(); !r) return makeError(base_what + ": " + r.error().message);
  if (auto r = hw->base_->activate(); !r) return makeError(base_what + ": " + r.error().message);
  hw->names_.push_back("base: " + base_what.substr(7));

  if (config.joystick.backend == "evdev") {
    const std::string what =
        "[joystick] backend = \"evdev\", " +
        (config.evdev.path.empty() ? "name " + quoted(config.evdev.name) : "device " + config.evdev.path);
    hw->joystick_ = std::make_unique<drivers::hw::EvdevJoystick>(config.evdev, clock);
    if (auto r = hw->joystick_->configure(); !r) return makeError(what + ": " + r.error().message);
    if (auto r = hw->joystick_->activate(); !r) return makeError(what + ": " + r.error().message);
    hw->names_.push_back("joystick: " + what.substr(11));
  }
  if (config.gpio.backend == "gpiod") {
    const std::string what = "[gpio] backend = \"gpiod\"";
    hw->gpio_ = std::make_unique<drivers::hw::GpiodBackend>(config.gpiod);
    if (auto r = hw->gpio_->configure(); !r) return makeError(what + ": " + r.error().message);
    if (auto r = hw->gpio_->activate(); !r) return makeError(what + ": " + r.error().message);
    hw->names_.push_back("gpio: libgpiod");
  }
  return hw;
}

HardwareDevices::~HardwareDevices() {
  stop();
}

FirmwareDevices HardwareDevices::devices() {
  FirmwareDevices d;
  d.camera = camera_.get();
  d.base = base_;
  d.joystick = joystick_.get();
  d.outputs = gpio_.get();
  d.buttons = gpio_.get();
  return d;
}

void HardwareDevices::stop() {
  if (stopped_) return;
  stopped_ = true;
  // Motors off first (Pioneer: VEL 0, RVEL 0, ENABLE 0; AgileX: zero
  // commands), then the link's own end (STOP + CLOSE, protocols.md §1).
  // A failed transition at the end is not an error to report: the device
  // is gone, and the base's own watchdog stops it.
  if (base_ != nullptr && base_->state() == drivers::LifecycleState::kActive)
    static_cast<void>(base_->deactivate());
  if (pioneer_) pioneer_->shutdown();
  if (gpio_ && gpio_->state() == drivers::LifecycleState::kActive) static_cast<void>(gpio_->deactivate());
  if (joystick_ && joystick_->state() == drivers::LifecycleState::kActive)
    static_cast<void>(joystick_->deactivate());
  camera_.reset();  // the capture thread ends
}

std::string HardwareDevices::describe() const {
  std::string out;
  for (const std::string& n : names_) out += (out.empty() ? "" : "; ") + n;
  return out;
}

}  // namespace vigil::app
