#include "vigil/drivers/hw/gpiod_backend.hpp"

#include <gpiod.h>

#include <cerrno>
#include <cstring>
#include <ctime>

namespace vigil::drivers::hw {

namespace {
constexpr const char* kDevice = "gpiod";

std::string where(const char* role, const GpiodLineConfig& line) {
  return std::string(kDevice) + " " + role + " (" + line.chip + ":" + std::to_string(line.offset) + ")";
}

int biasFlags(GpioBias bias) {
  switch (bias) {
    case GpioBias::kAsIs:
      return 0;
    case GpioBias::kPullUp:
      return GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP;
    case GpioBias::kPullDown:
      return GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_DOWN;
    case GpioBias::kDisabled:
      return GPIOD_LINE_REQUEST_FLAG_BIAS_DISABLE;
  }
  return 0;
}
}  // namespace

Expected<void> GpiodConfig::validate() const {
  if (debounce_ns < 0) return makeError("gpiod: debounce_ns must be >= 0");
  if (consumer.empty()) return makeError("gpiod: consumer must not be empty");
  struct Role {
    const char* name;
    const GpiodLineConfig* line;
    bool output;
  };
  std::array<Role, kGpioButtonCount + kGpioOutputCount> roles{};
  std::size_t n = 0;
  for (std::size_t i = 0; i < kGpioButtonCount; ++i) {
    roles[n++] = {toString(static_cast<GpioButton>(i)), &buttons[i], false};
  }
  for (std::size_t i = 0; i < kGpioOutputCount; ++i) {
    roles[n++] = {toString(static_cast<GpioOutput>(i)), &outputs[i], true};
  }
  for (std::size_t i = 0; i < n; ++i) {
    const GpiodLineConfig& line = *roles[i].line;
    if (line.offset < -1)
      return makeError(where(roles[i].name, line) + ": offset must be >= 0 (or -1: not wired)");
    if (!line.wired()) continue;
    if (line.chip.empty()) return makeError(where(roles[i].name, line) + ": no chip given");
    if (roles[i].output && line.bias != GpioBias::kAsIs) {
      return makeError(where(roles[i].name, line) + ": bias applies to inputs only");
    }
    for (std::size_t j = 0; j < i; ++j) {
      const GpiodLineConfig& other = *roles[j].line;
      if (other.wired() && other.chip == line.chip && other.offset == line.offset) {
        return makeError(where(roles[i].name, line) + ": same line as " + roles[j].name);
      }
    }
  }
  return {};
}

GpiodBackend::GpiodBackend(GpiodConfig config)
    : config_(std::move(config)), debouncer_(config_.debounce_ns) {}

GpiodBackend::~GpiodBackend() {
  releaseAll();
}

gpiod_chip* GpiodBackend::chipFor(const std::string& descriptor, std::string& error) {
  for (auto& open : chips_) {
    if (open.chip != nullptr && open.descriptor == descriptor) return open.chip;
  }
  for (auto& open : chips_) {
    if (open.chip != nullptr) continue;
    gpiod_chip* chip = ::gpiod_chip_open_lookup(descriptor.c_str());
    if (chip == nullptr) {
      error = std::string("open chip '") + descriptor + "': " + std::strerror(errno);
      return nullptr;
    }
    open.descriptor = descriptor;
    open.chip = chip;
    return chip;
  }
  error = "too many chips";
  return nullptr;
}

gpiod_line* GpiodBackend::requestLine(const GpiodLineConfig& cfg, int request_type, int flags,
                                      const char* what, std::string& error) {
  gpiod_chip* chip = chipFor(cfg.chip, error);
  if (chip == nullptr) return nullptr;
  gpiod_line* line = ::gpiod_chip_get_line(chip, static_cast<unsigned>(cfg.offset));
  if (line == nullptr) {
    error = std::string("get line: ") + std::strerror(errno);
    return nullptr;
  }
  gpiod_line_request_config request{};
  request.consumer = config_.consumer.c_str();
  request.request_type = request_type;
  request.flags = flags;
  if (::gpiod_line_request(line, &request, 0) < 0) {
    error = std::string("request ") + what + ": " + std::strerror(errno);
    return nullptr;
  }
  return line;
}

Expected<void> GpiodBackend::configure() {
  if (auto ok = lifecycle_.checkConfigure(kDevice); !ok) return ok;
  if (auto ok = config_.validate(); !ok) return ok;
  releaseAll();
  debouncer_ = ButtonDebouncer(config_.debounce_ns);
  health_ = GpiodHealth{};
  head_ = 0;
  count_ = 0;
  auto fail = [this](const std::string& message) -> Expected<void> {
    releaseAll();
    return makeError(message);
  };
  // Outputs first: requested with the value "off" (logical 0: the kernel
  // applies active-low), so nothing sounds between request and set().
  for (std::size_t i = 0; i < kGpioOutputCount; ++i) {
    const GpiodLineConfig& cfg = config_.outputs[i];
    if (!cfg.wired()) continue;
    const int flags = cfg.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
    std::string error;
    gpiod_line* line = requestLine(cfg, GPIOD_LINE_REQUEST_DIRECTION_OUTPUT, flags, "output", error);
    if (line == nullptr) return fail(where(toString(static_cast<GpioOutput>(i)), cfg) + ": " + error);
    output_lines_[i] = line;
    driven_[i] = false;
  }
  for (std::size_t i = 0; i < kGpioButtonCount; ++i) {
    const GpiodLineConfig& cfg = config_.buttons[i];
    if (!cfg.wired()) continue;
    const int flags = (cfg.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0) | biasFlags(cfg.bias);
    std::string error;
    gpiod_line* line =
        requestLine(cfg, GPIOD_LINE_REQUEST_EVENT_BOTH_EDGES, flags, "both-edge events", error);
    if (line == nullptr) return fail(where(toString(static_cast<GpioButton>(i)), cfg) + ": " + error);
    button_lines_[i] = line;
  }
  lifecycle_.commit(LifecycleState::kInactive);
  return {};
}

Expected<void> GpiodBackend::activate() {
  if (auto ok = lifecycle_.checkActivate(kDevice); !ok) return ok;
  lifecycle_.commit(LifecycleState::kActive);
  return {};
}

Expected<void> GpiodBackend::deactivate() {
  if (auto ok = lifecycle_.checkDeactivate(kDevice); !ok) return ok;
  allOff();
  lifecycle_.commit(LifecycleState::kInactive);
  return {};
}

void GpiodBackend::allOff() {
  for (std::size_t i = 0; i < kGpioOutputCount; ++i) {
    driven_[i] = false;
    if (output_lines_[i] == nullptr) continue;
    if (::gpiod_line_set_value(output_lines_[i], 0) < 0) ++health_.set_failures;
  }
}

void GpiodBackend::releaseAll() {
  allOff();
  for (auto*& line : output_lines_) {
    if (line != nullptr) ::gpiod_line_release(line);
    line = nullptr;
  }
  for (auto*& line : button_lines_) {
    if (line != nullptr) ::gpiod_line_release(line);
    line = nullptr;
  }
  for (auto& open : chips_) {
    if (open.chip != nullptr) ::gpiod_chip_close(open.chip);
    open.chip = nullptr;
    open.descriptor.clear();
  }
}

void GpiodBackend::set(GpioOutput line, bool active, std::int64_t /*stamp_ns*/) {
  const auto i = static_cast<std::size_t>(line);
  if (!lifecycle_.active()) {
    if (active) ++health_.set_rejected;
    return;
  }
  if (output_lines_[i] == nullptr) {  // not wired: remember the wish only
    driven_[i] = active;
    return;
  }
  if (::gpiod_line_set_value(output_lines_[i], active ? 1 : 0) < 0) {
    ++health_.set_failures;
    return;
  }
  driven_[i] = active;
}

void GpiodBackend::service() {
  timespec zero{};
  for (std::size_t i = 0; i < kGpioButtonCount; ++i) {
    gpiod_line* line = button_lines_[i];
    if (line == nullptr) continue;
    for (int n = 0; n < kMaxEdgesPerLine; ++n) {
      const int ready = ::gpiod_line_event_wait(line, &zero);  // 0 timeout: never waits
      if (ready == 0) break;
      gpiod_line_event event{};
      if (ready < 0 || ::gpiod_line_event_read(line, &event) < 0) {
        ++health_.event_failures;
        break;
      }
      ++health_.edges;
      const std::int64_t stamp = static_cast<std::int64_t>(event.ts.tv_sec) * 1'000'000'000 +
                                 static_cast<std::int64_t>(event.ts.tv_nsec);
      const auto button = static_cast<GpioButton>(i);
      // Rising = logically active (the kernel applies active-low).
      const bool active = event.event_type == GPIOD_LINE_EVENT_RISING_EDGE;
      if (!debouncer_.edge(button, active, stamp)) {
        if (active) ++health_.bounces;
        continue;
      }
      ++health_.presses;
      if (count_ == kPressCapacity) {
        ++health_.presses_dropped;
        continue;
      }
      ring_[(head_ + count_) % kPressCapacity] = ButtonPress{button, stamp};
      ++count_;
    }
  }
}

bool GpiodBackend::nextPress(ButtonPress& press) {
  service();
  if (count_ == 0) return false;
  press = ring_[head_];
  head_ = (head_ + 1) % kPressCapacity;
  --count_;
  return true;
}

}  // namespace vigil::drivers::hw
