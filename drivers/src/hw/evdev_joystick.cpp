#include "vigil/drivers/hw/evdev_joystick.hpp"

#include <fcntl.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

namespace vigil::drivers::hw {

namespace {
constexpr const char* kDevice = "evdev joystick";

// Bit `bit` of a kernel bitmap as EVIOCGBIT / EVIOCGKEY return it.
bool testBit(std::span<const std::uint8_t> bits, unsigned bit) {
  const std::size_t byte = bit / 8U;
  return byte < bits.size() && ((static_cast<unsigned>(bits[byte]) >> (bit % 8U)) & 1U) != 0;
}
}  // namespace

int evdevAxisIndex(std::uint16_t code) {
  for (std::size_t i = 0; i < kEvdevAxisCodes.size(); ++i) {
    if (kEvdevAxisCodes[i] == code) return static_cast<int>(i);
  }
  return -1;
}

int evdevButtonIndex(std::uint16_t code) {
  for (std::size_t i = 0; i < kEvdevButtonCodes.size(); ++i) {
    if (kEvdevButtonCodes[i] == code) return static_cast<int>(i);
  }
  return -1;
}

float normaliseEvdevAxis(const EvdevAxisRange& range, std::int32_t value) {
  if (!range.present || range.maximum <= range.minimum) return 0.0F;
  const double centre = 0.5 * (static_cast<double>(range.minimum) + static_cast<double>(range.maximum));
  const double half = 0.5 * (static_cast<double>(range.maximum) - static_cast<double>(range.minimum));
  const double offset = static_cast<double>(value) - centre;
  if (std::abs(offset) <= static_cast<double>(std::max(range.flat, 0))) return 0.0F;
  // Flipped: evdev's negative (up, left) is joystick.hpp's positive (§4).
  return static_cast<float>(-std::clamp(offset / half, -1.0, 1.0));
}

void EvdevStateMachine::reset(std::int64_t now_ns) {
  pending_ = JoystickState{};
  committed_ = JoystickState{};
  committed_.stamp_ns = now_ns;
  dropping_ = false;
}

void EvdevStateMachine::setConnected(bool connected, std::int64_t now_ns) {
  if (!connected) {
    // Gone: nothing of the old state may drive the robot (joystick.hpp).
    pending_ = JoystickState{};
    dropping_ = false;
  }
  pending_.connected = connected;
  committed_ = pending_;
  committed_.stamp_ns = now_ns;
}

void EvdevStateMachine::commit(std::int64_t now_ns) {
  const bool changed = pending_.axes != committed_.axes || pending_.buttons != committed_.buttons ||
                       pending_.connected != committed_.connected;
  const std::int64_t stamp = changed ? now_ns : committed_.stamp_ns;
  committed_ = pending_;
  committed_.stamp_ns = stamp;
}

EvdevStateMachine::Result EvdevStateMachine::feed(const input_event& event, std::int64_t now_ns) {
  if (event.type == EV_SYN && event.code == SYN_DROPPED) {
    // The kernel's buffer overflowed: the events since the last report are
    // incomplete. Drop them and all up to the next SYN_REPORT (§4).
    dropping_ = true;
    pending_ = committed_;
    ++dropped_reports_;
    return Result::kDropped;
  }
  if (dropping_) {
    if (event.type == EV_SYN && event.code == SYN_REPORT) {
      dropping_ = false;
      return Result::kResyncNeeded;
    }
    return Result::kNone;
  }
  switch (event.type) {
    case EV_SYN:
      if (event.code == SYN_REPORT) {
        commit(now_ns);
        return Result::kCommitted;
      }
      ++ignored_events_;
      return Result::kNone;
    case EV_ABS: {
      const int axis = evdevAxisIndex(event.code);
      if (axis < 0) {
        ++ignored_events_;
        return Result::kNone;
      }
      const auto i = static_cast<std::size_t>(axis);
      pending_.axes[i] = normaliseEvdevAxis(ranges_[i], event.value);
      return Result::kNone;
    }
    case EV_KEY: {
      const int button = evdevButtonIndex(event.code);
      if (button < 0) {
        ++ignored_events_;
        return Result::kNone;
      }
      const std::uint32_t bit = 1U << static_cast<unsigned>(button);
      // 1 press, 2 autorepeat (still held), 0 release.
      pending_.buttons = event.value != 0 ? (pending_.buttons | bit) : (pending_.buttons & ~bit);
      return Result::kNone;
    }
    default:
      ++ignored_events_;
      return Result::kNone;
  }
}

void EvdevStateMachine::resync(const std::array<std::int32_t, kJoystickAxes>& raw_axes,
                               std::span<const std::uint8_t> key_bits, std::int64_t now_ns) {
  for (std::size_t i = 0; i < kJoystickAxes; ++i)
    pending_.axes[i] = normaliseEvdevAxis(ranges_[i], raw_axes[i]);
  std::uint32_t buttons = 0;
  for (std::size_t i = 0; i < kEvdevButtonCodes.size(); ++i) {
    if (testBit(key_bits, kEvdevButtonCodes[i])) buttons |= 1U << i;
  }
  pending_.buttons = buttons;
  dropping_ = false;
  commit(now_ns);
}

Expected<void> EvdevConfig::validate() const {
  if (path.empty() && name.empty()) {
    return makeError("evdev joystick: set either path (/dev/input/eventN) or name (device name to match)");
  }
  if (path.size() >= 255 || search_dir.size() >= 200) {
    return makeError("evdev joystick: path or search_dir too long");
  }
  if (reopen_period_ns <= 0) return makeError("evdev joystick: reopen_period_ns must be > 0");
  return {};
}

EvdevJoystick::EvdevJoystick(EvdevConfig config, const rtos::Clock& clock)
    : config_(std::move(config)), clock_(clock) {}

EvdevJoystick::~EvdevJoystick() {
  if (fd_ >= 0) ::close(fd_);
}

Expected<void> EvdevJoystick::configure() {
  if (auto ok = lifecycle_.checkConfigure(kDevice); !ok) return ok;
  if (auto ok = config_.validate(); !ok) return ok;
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  open_path_[0] = '\0';
  health_data_ = EvdevHealth{};
  ever_connected_ = false;
  const std::int64_t now = clock_.now();
  machine_.reset(now);
  if (!tryOpen(now)) {
    const int error = errno;
    if (config_.required) {
      const std::string what = config_.path.empty()
                                   ? "no device named '" + config_.name + "' in " + config_.search_dir
                                   : config_.path + ": " + std::strerror(error);
      return makeError(std::string(kDevice) + ": configure: " + what);
    }
    reopen_at_ns_ = now + config_.reopen_period_ns;
  }
  publish();
  lifecycle_.commit(LifecycleState::kInactive);
  state_.store(LifecycleState::kInactive, std::memory_order_release);
  return {};
}

Expected<void> EvdevJoystick::activate() {
  if (auto ok = lifecycle_.checkActivate(kDevice); !ok) return ok;
  lifecycle_.commit(LifecycleState::kActive);
  state_.store(LifecycleState::kActive, std::memory_order_release);
  return {};
}

Expected<void> EvdevJoystick::deactivate() {
  if (auto ok = lifecycle_.checkDeactivate(kDevice); !ok) return ok;
  lifecycle_.commit(LifecycleState::kInactive);
  state_.store(LifecycleState::kInactive, std::memory_order_release);
  return {};
}

bool EvdevJoystick::latest(JoystickState& state) const {
  if (state_.load(std::memory_order_acquire) != LifecycleState::kActive) return false;
  return published_.load(state);
}

EvdevHealth EvdevJoystick::health() const {
  EvdevHealth health;
  (void)health_.load(health);
  return health;
}

bool EvdevJoystick::openNode(const char* path, bool match_name) {
  const int fd = ::open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return false;
  if (match_name) {
    std::array<char, 256> name{};
    if (::ioctl(fd, EVIOCGNAME(name.size() - 1), name.data()) < 0 ||
        std::strstr(name.data(), config_.name.c_str()) == nullptr) {
      ::close(fd);
      errno = ENOENT;
      return false;
    }
  }
  fd_ = fd;
  std::snprintf(open_path_.data(), open_path_.size(), "%s", path);
  return true;
}

// Opens the configured node, or the first event node whose name matches;
// reads the axis ranges and the current state. No heap: fixed buffers.
bool EvdevJoystick::tryOpen(std::int64_t now_ns) {
  bool opened = false;
  if (!config_.path.empty()) {
    opened = openNode(config_.path.c_str(), /*match_name=*/false);
  } else {
    std::array<char, 256> path{};
    for (int n = 0; n < kScanNodes && !opened; ++n) {
      std::snprintf(path.data(), path.size(), "%s/event%d", config_.search_dir.c_str(), n);
      opened = openNode(path.data(), /*match_name=*/true);
    }
  }
  if (!opened) {
    ++health_data_.open_failures;
    return false;
  }
  EvdevAxisRanges ranges{};
  std::array<std::uint8_t, (ABS_MAX + 8) / 8> abs_bits{};
  if (::ioctl(fd_, EVIOCGBIT(EV_ABS, abs_bits.size()), abs_bits.data()) >= 0) {
    for (std::size_t i = 0; i < kJoystickAxes; ++i) {
      input_absinfo info{};
      if (testBit(abs_bits, kEvdevAxisCodes[i]) &&
          ::ioctl(fd_, EVIOCGABS(static_cast<unsigned>(kEvdevAxisCodes[i])), &info) >= 0) {
        ranges[i] = {true, info.minimum, info.maximum, info.flat};
      }
    }
  }
  machine_.setRanges(ranges);
  if (!readDeviceState(now_ns)) {
    ::close(fd_);
    fd_ = -1;
    open_path_[0] = '\0';
    ++health_data_.open_failures;
    return false;
  }
  if (ever_connected_) ++health_data_.reconnects;
  ever_connected_ = true;
  health_data_.connected = true;
  return true;
}

// EVIOCGABS / EVIOCGKEY: the device's state now (after open and after
// SYN_DROPPED, §4).
bool EvdevJoystick::readDeviceState(std::int64_t now_ns) {
  std::array<std::int32_t, kJoystickAxes> raw{};
  for (std::size_t i = 0; i < kJoystickAxes; ++i) {
    if (!machine_.ranges()[i].present) continue;
    input_absinfo info{};
    if (::ioctl(fd_, EVIOCGABS(static_cast<unsigned>(kEvdevAxisCodes[i])), &info) < 0) return false;
    raw[i] = info.value;
  }
  std::array<std::uint8_t, (KEY_MAX + 8) / 8> keys{};
  if (::ioctl(fd_, EVIOCGKEY(keys.size()), keys.data()) < 0) return false;
  machine_.setConnected(true, now_ns);
  machine_.resync(raw, keys, now_ns);
  return true;
}

void EvdevJoystick::disconnect(std::int64_t now_ns) {
  ::close(fd_);
  fd_ = -1;
  open_path_[0] = '\0';
  machine_.setConnected(false, now_ns);
  health_data_.connected = false;
  ++health_data_.disconnects;
  reopen_at_ns_ = now_ns + config_.reopen_period_ns;
}

void EvdevJoystick::service(std::int64_t now_ns) {
  if (state_.load(std::memory_order_acquire) == LifecycleState::kUnconfigured) return;
  if (fd_ < 0) {
    if (now_ns >= reopen_at_ns_ && !tryOpen(now_ns)) reopen_at_ns_ = now_ns + config_.reopen_period_ns;
    publish();
    return;
  }
  for (int round = 0; round < 8; ++round) {
    const ssize_t got = ::read(fd_, events_.data(), sizeof(events_));
    if (got < 0) {
      if (errno == EAGAIN || errno == EINTR) break;
      disconnect(now_ns);  // ENODEV: unplugged (or any read error): stop now
      break;
    }
    if (got == 0) {
      disconnect(now_ns);
      break;
    }
    const std::size_t count = static_cast<std::size_t>(got) / sizeof(input_event);
    health_data_.events += static_cast<std::uint32_t>(count);
    for (std::size_t i = 0; i < count; ++i) {
      const EvdevStateMachine::Result result = machine_.feed(events_[i], now_ns);
      if (result == EvdevStateMachine::Result::kResyncNeeded && !readDeviceState(now_ns)) {
        ++health_data_.resync_failures;
        disconnect(now_ns);
        break;
      }
    }
    if (fd_ < 0 || static_cast<std::size_t>(got) < sizeof(events_)) break;
  }
  health_data_.dropped_reports = machine_.droppedReports();
  publish();
}

void EvdevJoystick::publish() {
  published_.store(machine_.state());
  health_.store(health_data_);
}

}  // namespace vigil::drivers::hw
