#pragma once
// The robot's GPIO lines through libgpiod 1.6 (Debian 12: libgpiod-dev
// 1.6.3; protocols.md §3), behind the project's GpioOutputs / GpioButtons
// (drivers/gpio.hpp) so that a libgpiod 2.x backend can follow.
//
// Each role (buttons teach/patrol/reset in; alarm lamp, fault lamp, siren
// out) maps to a chip (name "gpiochip0", path "/dev/gpiochip0", label or
// number: gpiod_chip_open_lookup) and a line offset, with active-low wiring
// handled by the kernel (GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW), so that
// `active` always means pressed / lit / sounding. A role with offset -1 is
// not wired.
//
// Safe defaults: configure() requests every output with the value "off", so
// a line is never driven on between request and first set(); deactivate()
// and the destructor drive them off before releasing them. After a crash the
// kernel releases the lines of the dead process: what the pin does then is
// the controller's (most keep the last level, gpio-sim falls back to its
// pull), so the siren must be wired with a pull to "off" and the firmware's
// restart requests it off again at once.
//
// Buttons: both-edge events (optionally with a bias pull-up / pull-down),
// read without waiting (gpiod_line_event_wait with a zero timeout), each
// edge fed to ButtonDebouncer with the kernel's event timestamp
// (CLOCK_MONOTONIC, the robot's clock), presses queued in a fixed ring.
//
// Threads: one (the io task) calls everything. No exceptions, no heap after
// configure(); failures are counted in GpiodHealth and never thrown.
#include <array>
#include <cstdint>
#include <string>

#include "vigil/drivers/gpio.hpp"
#include "vigil/drivers/lifecycle.hpp"
#include "vigil/dsp/expected.hpp"

struct gpiod_chip;
struct gpiod_line;

namespace vigil::drivers::hw {

enum class GpioBias : std::uint8_t { kAsIs, kPullUp, kPullDown, kDisabled };

struct GpiodLineConfig {
  std::string chip;  // name, path, label or number (gpiod_chip_open_lookup)
  int offset = -1;   // -1: role not wired
  bool active_low = false;
  GpioBias bias = GpioBias::kAsIs;  // inputs only; kernel 5.5+

  bool wired() const { return offset >= 0; }
};

struct GpiodConfig {
  std::string consumer = "vigil";                           // shown by gpioinfo
  std::array<GpiodLineConfig, kGpioButtonCount> buttons{};  // indexed by GpioButton
  std::array<GpiodLineConfig, kGpioOutputCount> outputs{};  // indexed by GpioOutput
  std::int64_t debounce_ns = 30'000'000;

  // Error for a wired role without a chip, a negative offset other than -1,
  // two roles on the same line, a bias on an output, a negative debounce.
  Expected<void> validate() const;
};

struct GpiodHealth {
  std::uint32_t set_failures = 0;    // gpiod_line_set_value failed
  std::uint32_t set_rejected = 0;    // set() while not ACTIVE (the line stays off)
  std::uint32_t event_failures = 0;  // gpiod_line_event_wait / _read failed
  std::uint32_t edges = 0;
  std::uint32_t bounces = 0;  // edges the debouncer discarded
  std::uint32_t presses = 0;
  std::uint32_t presses_dropped = 0;  // press ring full (nobody read nextPress())
  bool ok() const { return set_failures == 0 && event_failures == 0; }
};

class GpiodBackend final : public GpioOutputs, public GpioButtons {
 public:
  explicit GpiodBackend(GpiodConfig config);
  ~GpiodBackend() override;
  GpiodBackend(const GpiodBackend&) = delete;
  GpiodBackend& operator=(const GpiodBackend&) = delete;

  // Opens the chips and requests every wired line (outputs off).
  Expected<void> configure();
  Expected<void> activate();
  // Every output off; set() is refused until activate().
  Expected<void> deactivate();
  LifecycleState state() const { return lifecycle_.state(); }

  void set(GpioOutput line, bool active, std::int64_t stamp_ns) override;
  bool get(GpioOutput line) const override { return driven_[static_cast<std::size_t>(line)]; }
  // Drains pending edges, then the oldest debounced press.
  bool nextPress(ButtonPress& press) override;
  // Drains pending edges into the press ring (the io task's periodic call).
  void service();

  const GpiodHealth& health() const { return health_; }

  static constexpr std::size_t kPressCapacity = 32;
  static constexpr int kMaxEdgesPerLine = 16;  // per service(): the v1 kernel FIFO's depth

 private:
  void releaseAll();
  void allOff();
  gpiod_chip* chipFor(const std::string& descriptor, std::string& error);
  // Requests one line of `cfg` (request type and flags as libgpiod's); null
  // and `error` on failure.
  gpiod_line* requestLine(const GpiodLineConfig& cfg, int request_type, int flags, const char* what,
                          std::string& error);

  GpiodConfig config_;
  Lifecycle lifecycle_;
  ButtonDebouncer debouncer_;
  struct OpenChip {
    std::string descriptor;
    gpiod_chip* chip = nullptr;
  };
  std::array<OpenChip, kGpioButtonCount + kGpioOutputCount> chips_{};
  std::array<gpiod_line*, kGpioButtonCount> button_lines_{};
  std::array<gpiod_line*, kGpioOutputCount> output_lines_{};
  std::array<bool, kGpioOutputCount> driven_{};
  std::array<ButtonPress, kPressCapacity> ring_{};
  std::size_t head_ = 0;
  std::size_t count_ = 0;
  GpiodHealth health_{};
};

}  // namespace vigil::drivers::hw
