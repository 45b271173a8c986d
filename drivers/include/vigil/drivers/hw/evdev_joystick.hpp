#pragma once
// Gamepad over evdev (protocols.md §4): /dev/input/eventN opened
// non-blocking, axis ranges from EVIOCGABS, events committed on SYN_REPORT,
// SYN_DROPPED resynchronised with EVIOCGABS/EVIOCGKEY, unplug reported at
// once and the device re-opened when it returns. The deadman, turbo and
// scales are TeleopMapping's (joystick.hpp); this only delivers the state.
//
// Index tables (fixed, after ROS joy's order for an xpad-style pad; kernel
// Documentation/input/gamepad.rst names the codes):
//   axes    0 ABS_X (left stick, + = left)   1 ABS_Y (left stick, + = up)
//           2 ABS_Z (left trigger)           3 ABS_RX (right stick, + = left)
//           4 ABS_RY (right stick, + = up)   5 ABS_RZ (right trigger)
//           6 ABS_HAT0X (d-pad, + = left)    7 ABS_HAT0Y (d-pad, + = up)
//   buttons 0 BTN_SOUTH (A)  1 BTN_EAST (B)  2 BTN_NORTH (X)  3 BTN_WEST (Y)
//           4 BTN_TL  5 BTN_TR  6 BTN_SELECT  7 BTN_START  8 BTN_MODE
//           9 BTN_THUMBL  10 BTN_THUMBR  11 BTN_TL2  12 BTN_TR2
//           13 BTN_DPAD_UP  14 BTN_DPAD_DOWN  15 BTN_DPAD_LEFT  16 BTN_DPAD_RIGHT
// Normalisation: min..max → +1..−1, i.e. every axis is flipped (evdev
// reports negative for up and left; joystick.hpp wants + = up / left), so a
// trigger reads +1 released and −1 pulled, as ROS joy_linux reports it.
// Within ±flat of the centre an axis reads 0 (the kernel's own deadzone for
// the device); TeleopMapping's deadzone applies on top.
#include <linux/input.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <span>
#include <string>

#include "vigil/drivers/hw/can_seqlock.hpp"
#include "vigil/drivers/joystick.hpp"
#include "vigil/drivers/lifecycle.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers::hw {

inline constexpr std::array<std::uint16_t, kJoystickAxes> kEvdevAxisCodes = {
    ABS_X, ABS_Y, ABS_Z, ABS_RX, ABS_RY, ABS_RZ, ABS_HAT0X, ABS_HAT0Y};
inline constexpr std::array<std::uint16_t, 17> kEvdevButtonCodes = {
    BTN_SOUTH,  BTN_EAST,    BTN_NORTH,     BTN_WEST,      BTN_TL,        BTN_TR,
    BTN_SELECT, BTN_START,   BTN_MODE,      BTN_THUMBL,    BTN_THUMBR,    BTN_TL2,
    BTN_TR2,    BTN_DPAD_UP, BTN_DPAD_DOWN, BTN_DPAD_LEFT, BTN_DPAD_RIGHT};
static_assert(kEvdevButtonCodes.size() <= kJoystickButtons);

// Our index of an evdev code, -1 when not mapped.
int evdevAxisIndex(std::uint16_t code);
int evdevButtonIndex(std::uint16_t code);

struct EvdevAxisRange {
  bool present = false;
  std::int32_t minimum = 0;
  std::int32_t maximum = 0;
  std::int32_t flat = 0;
};
using EvdevAxisRanges = std::array<EvdevAxisRange, kJoystickAxes>;

// The raw value in −1..1 as described above; 0 for an absent or degenerate axis.
float normaliseEvdevAxis(const EvdevAxisRange& range, std::int32_t value);

// The event stream's state machine, without I/O: events accumulate into a
// pending state that SYN_REPORT commits; SYN_DROPPED discards everything up
// to and including the next SYN_REPORT, after which the owner must read the
// device state (EVIOCGABS / EVIOCGKEY) and call resync().
class EvdevStateMachine {
 public:
  enum class Result : std::uint8_t {
    kNone,          // accumulated (or ignored)
    kCommitted,     // SYN_REPORT: state() is the new frame
    kDropped,       // SYN_DROPPED: the stream lost events, dropping until SYN_REPORT
    kResyncNeeded,  // the SYN_REPORT after a drop: read the device state, call resync()
  };

  void setRanges(const EvdevAxisRanges& ranges) { ranges_ = ranges; }
  const EvdevAxisRanges& ranges() const { return ranges_; }
  // Back to a disconnected, all-zero state.
  void reset(std::int64_t now_ns);
  Result feed(const input_event& event, std::int64_t now_ns);
  // The device's whole state: each mapped axis's raw value, and the EVIOCGKEY
  // bitmap (bit n of byte n/8 = key code n held). Commits it.
  void resync(const std::array<std::int32_t, kJoystickAxes>& raw_axes, std::span<const std::uint8_t> key_bits,
              std::int64_t now_ns);
  void setConnected(bool connected, std::int64_t now_ns);

  const JoystickState& state() const { return committed_; }
  bool dropping() const { return dropping_; }
  std::uint32_t droppedReports() const { return dropped_reports_; }
  std::uint32_t ignoredEvents() const { return ignored_events_; }

 private:
  void commit(std::int64_t now_ns);

  EvdevAxisRanges ranges_{};
  JoystickState pending_{};
  JoystickState committed_{};
  bool dropping_ = false;
  std::uint32_t dropped_reports_ = 0;
  std::uint32_t ignored_events_ = 0;
};

struct EvdevConfig {
  std::string path;                       // /dev/input/eventN; empty: find the pad by `name`
  std::string name;                       // a substring of the device name (EVIOCGNAME)
  std::string search_dir = "/dev/input";  // where event0..event63 are looked for by name
  std::int64_t reopen_period_ns = 500'000'000;
  bool required = false;  // configure() fails when the pad is absent (else it waits for it)

  Expected<void> validate() const;
};

struct EvdevHealth {
  bool connected = false;
  std::uint32_t disconnects = 0;      // ENODEV / read error on an open pad
  std::uint32_t reconnects = 0;       // opened again after a disconnect
  std::uint32_t open_failures = 0;    // tries that found no pad
  std::uint32_t dropped_reports = 0;  // SYN_DROPPED seen (each resynchronised)
  std::uint32_t resync_failures = 0;  // EVIOCGABS / EVIOCGKEY failed after a drop
  std::uint32_t events = 0;
};
static_assert(std::is_trivially_copyable_v<EvdevHealth>);

class EvdevJoystick final : public Joystick {
 public:
  EvdevJoystick(EvdevConfig config, const rtos::Clock& clock);
  ~EvdevJoystick() override;

  Expected<void> configure() override;
  Expected<void> activate() override;
  Expected<void> deactivate() override;
  LifecycleState state() const override { return state_.load(std::memory_order_acquire); }
  bool latest(JoystickState& state) const override;

  // The io task's periodic call: reads every pending event (non-blocking),
  // notices an unplug at once, re-opens every reopen_period_ns while gone.
  void service(std::int64_t now_ns) override;
  EvdevHealth health() const;
  // The event node in use ("" while none): not for the control task.
  const char* devicePath() const { return open_path_.data(); }

  static constexpr int kScanNodes = 64;

 private:
  bool tryOpen(std::int64_t now_ns);
  bool openNode(const char* path, bool match_name);
  bool readDeviceState(std::int64_t now_ns);
  void disconnect(std::int64_t now_ns);
  void publish();

  EvdevConfig config_;
  const rtos::Clock& clock_;
  Lifecycle lifecycle_;
  std::atomic<LifecycleState> state_{LifecycleState::kUnconfigured};
  int fd_ = -1;
  bool ever_connected_ = false;
  std::int64_t reopen_at_ns_ = 0;
  std::array<char, 256> open_path_{};
  std::array<input_event, 64> events_{};
  EvdevStateMachine machine_;
  EvdevHealth health_data_{};
  SeqlockCell<JoystickState> published_;
  SeqlockCell<EvdevHealth> health_;
};

}  // namespace vigil::drivers::hw
