#include "vigil/drivers/hw/arcos_simulator.hpp"

#include <fcntl.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <utility>

#include "vigil/drivers/hw/serial_port.hpp"

namespace vigil::drivers::hw {

namespace {
using arcos::Command;
constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kDegToRad = std::numbers::pi / 180.0;

double ramp(double from, double to, double max_step) {
  return from + std::clamp(to - from, -max_step, max_step);
}
}  // namespace

// ---------------------------------------------------------------------------
// UnicyclePlant

void UnicyclePlant::command(double linear_mps, double angular_radps, std::int64_t now_ns) {
  advance(now_ns);
  target_v_ = linear_mps;
  target_w_ = angular_radps;
}

void UnicyclePlant::advance(std::int64_t now_ns) {
  if (!started_) {
    started_ = true;
    last_ns_ = now_ns;
    return;
  }
  if (now_ns <= last_ns_) return;
  const double dt = static_cast<double>(now_ns - last_ns_) / 1e9;
  last_ns_ = now_ns;
  if (stalled_) {
    v_ = w_ = 0.0;  // wheels blocked: nothing moves
    return;
  }
  v_ = ramp(v_, target_v_, params_.linear_accel_mps2 * dt);
  w_ = ramp(w_, target_w_, params_.angular_accel_radps2 * dt);
  // Exact arc for constant (v, w) over dt.
  if (std::abs(w_) > 1e-9) {
    const double th1 = th_ + w_ * dt;
    x_ += v_ / w_ * (std::sin(th1) - std::sin(th_));
    y_ -= v_ / w_ * (std::cos(th1) - std::cos(th_));
    th_ = th1;
  } else {
    x_ += v_ * dt * std::cos(th_);
    y_ += v_ * dt * std::sin(th_);
  }
}

ArcosPlantState UnicyclePlant::state() const {
  const double half = 0.5 * w_ * params_.track_m;
  return {x_, y_, th_, v_ - half, v_ + half, stalled_};
}

// ---------------------------------------------------------------------------
// ArcosSimulator

ArcosSimulator::ArcosSimulator(ArcosSimulatorParams params, ArcosPlant* plant)
    : params_(std::move(params)),
      own_plant_(UnicyclePlantParams{0.3, 100.0 * kDegToRad, params_.track_m}),
      plant_(plant != nullptr ? plant : &own_plant_) {
  out_.reserve(8192);
}

ArcosSimulator::~ArcosSimulator() {
  unplug();
  if (!params_.link_path.empty()) {
    std::error_code ec;
    std::filesystem::remove(params_.link_path, ec);
  }
}

const std::string& ArcosSimulator::devicePath() const {
  return params_.link_path.empty() ? slave_path_ : params_.link_path;
}

Expected<void> ArcosSimulator::start() {
  return plugIn();
}

Expected<void> ArcosSimulator::plugIn() {
  if (master_ >= 0) return {};
  const int m = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (m < 0) return makeError(std::string("arcos simulator: posix_openpt: ") + std::strerror(errno));
  if (grantpt(m) != 0 || unlockpt(m) != 0) {
    const int e = errno;
    ::close(m);
    return makeError(std::string("arcos simulator: grantpt/unlockpt: ") + std::strerror(e));
  }
  char name[128];
  if (ptsname_r(m, name, sizeof name) != 0) {
    const int e = errno;
    ::close(m);
    return makeError(std::string("arcos simulator: ptsname: ") + std::strerror(e));
  }
  // Raw on the slave side (that is where the line discipline sits): no echo
  // of what we send back to us, no CR/LF mapping. Held open so that it stays
  // so while the driver closes and reopens its end.
  const int s = ::open(name, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (s < 0 || makeRaw(s, 9600) != 0 || makeRaw(m, 0) != 0) {
    const int e = errno;
    if (s >= 0) ::close(s);
    ::close(m);
    return makeError(std::string("arcos simulator: ") + name + ": raw mode: " + std::strerror(e));
  }
  master_ = m;
  slave_hold_ = s;
  slave_path_ = name;
  if (!params_.link_path.empty()) {
    std::error_code ec;
    std::filesystem::remove(params_.link_path, ec);
    std::filesystem::create_symlink(slave_path_, params_.link_path, ec);
    if (ec) return makeError("arcos simulator: symlink " + params_.link_path + ": " + ec.message());
  }
  // Power on: waiting for SYNC0, motors off.
  state_ = State::kSync0;
  motors_ = false;
  set_v_ = set_w_ = 0.0;
  host_baud_ = 9600;
  parser_.reset();
  out_.clear();
  return {};
}

void ArcosSimulator::unplug() {
  if (master_ < 0) return;
  ::close(master_);
  if (slave_hold_ >= 0) ::close(slave_hold_);
  master_ = slave_hold_ = -1;
  // Lost power: the next plug-in starts from scratch.
  state_ = State::kSync0;
  motors_ = false;
  set_v_ = set_w_ = 0.0;
  plant_->command(0.0, 0.0, now_ns_);
  x_mm_ = y_mm_ = th_ = 0.0;
  plant_seen_ = false;
  out_.clear();
}

void ArcosSimulator::setPlant(ArcosPlant* plant) {
  plant_ = plant != nullptr ? plant : &own_plant_;
  plant_seen_ = false;  // the counters carry on from the new plant's pose
}

void ArcosSimulator::setEstop(bool pressed) {
  estop_ = pressed;
  if (pressed) {
    motors_ = false;  // the P3-AT needs ENABLE again after its e-stop
    set_v_ = set_w_ = 0.0;
  }
}

void ArcosSimulator::send(const arcos::Frame& f) {
  if (f.size == 0) return;
  std::size_t n = f.size;
  const std::size_t at = out_.size();
  if (truncate_next_ && arcos::isSipType(f.bytes[3])) {
    truncate_next_ = false;
    n = f.size / 2;
  }
  out_.insert(out_.end(), f.bytes.begin(), f.bytes.begin() + static_cast<std::ptrdiff_t>(n));
  if (bad_checksum_left_ > 0 && n == f.size) {
    --bad_checksum_left_;
    out_.back() = static_cast<std::uint8_t>(out_.back() ^ 0xFFU);
  }
  for (std::size_t i = at; i < out_.size() && corrupt_left_ > 0; ++i, --corrupt_left_)
    out_[i] = static_cast<std::uint8_t>(out_[i] ^ 0x5AU);
}

void ArcosSimulator::flushOut() {
  if (out_.empty() || master_ < 0) return;
  int queued = 0;
  if (slave_hold_ < 0 || ::ioctl(slave_hold_, FIONREAD, &queued) != 0) queued = 0;
  const ssize_t n = ::write(master_, out_.data(), out_.size());
  deliver_target_ = static_cast<std::size_t>(queued) + static_cast<std::size_t>(std::max<ssize_t>(n, 0));
  if (n > 0) {
    out_.erase(out_.begin(), out_.begin() + n);
    counts_.bytes_written += static_cast<std::uint64_t>(n);
  }
  if (out_.size() > 65536) out_.clear();  // nobody reads: a real UART drops too
}

namespace {
// Waits (50 us naps) until `fd` has at least `bytes` to read.
bool waitQueued(int fd, std::size_t bytes, int timeout_ms) {
  if (fd < 0) return false;
  for (int i = 0; i <= timeout_ms * 20; ++i) {
    int queued = 0;
    if (::ioctl(fd, FIONREAD, &queued) != 0) return false;
    if (static_cast<std::size_t>(queued) >= bytes) return true;
    ::usleep(50);
  }
  return false;
}
}  // namespace

bool ArcosSimulator::waitDelivered(int timeout_ms) const {
  return waitQueued(slave_hold_, deliver_target_, timeout_ms);
}

bool ArcosSimulator::waitReceivable(std::size_t bytes, int timeout_ms) const {
  return waitQueued(master_, bytes, timeout_ms);
}

void ArcosSimulator::closeConnection() {
  state_ = State::kSync0;
  motors_ = false;
  set_v_ = set_w_ = 0.0;
  ++counts_.closes;
}

void ArcosSimulator::handle(const std::uint8_t* payload, std::size_t size, std::int64_t now_ns) {
  arcos::DecodedCommand c;
  if (!arcos::decodeCommand(payload, size, c)) return;
  if (state_ != State::kOpen) {
    // Not connected: 0/1/2 are SYNC0/1/2, echoed verbatim (§1); SYNC2's
    // echo carries name, class and subclass. OPEN after SYNC2 connects.
    if (c.number <= 2 && state_ != State::kReady) {
      if (wrong_echo_left_ > 0) {
        --wrong_echo_left_;
        arcos::Sip sip;
        send(arcos::encodeSip(sip));  // what a controller still open from before would say
        return;
      }
      if (c.number == 0)
        state_ = State::kSync1;
      else if (c.number == 1 && state_ == State::kSync1)
        state_ = State::kSync2;
      else if (c.number == 2 && state_ == State::kSync2)
        state_ = State::kReady;
      else
        state_ = State::kSync0;  // out of order: start again
      ++counts_.syncs[c.number];
      if (c.number < 2) {
        send(arcos::command(static_cast<Command>(c.number)));
      } else {
        std::array<std::uint8_t, arcos::kMaxPayload> p{};
        std::size_t n = 0;
        p[n++] = 2;
        for (const std::string* s : {&params_.name, &params_.robot_class, &params_.subclass}) {
          const std::size_t len = std::min<std::size_t>(s->size(), 60);
          std::memcpy(p.data() + n, s->data(), len);
          n += len;
          p[n++] = 0;
        }
        send(arcos::frame(p.data(), n));
      }
      return;
    }
    if (state_ == State::kReady && c.number == static_cast<std::uint8_t>(Command::kOpen)) {
      state_ = State::kOpen;
      ++counts_.opens;
      next_sip_ns_ = now_ns + params_.sip_period_ns;
      last_command_ns_ = now_ns;
      watchdog_tripped_ = false;
      return;
    }
    if (state_ == State::kReady && c.number == static_cast<std::uint8_t>(Command::kSync0)) {
      state_ = State::kSync1;
      send(arcos::command(Command::kSync0));
    }
    return;  // nothing else means anything before OPEN
  }
  ++counts_.commands[c.number];
  // Any command feeds the watchdog (that is what PULSE is for).
  last_command_ns_ = now_ns;
  if (watchdog_tripped_) watchdog_tripped_ = false;
  const double arg = c.arg == arcos::DecodedCommand::Arg::kInt ? c.value : 0.0;
  switch (static_cast<Command>(c.number)) {
    case Command::kPulse:
    case Command::kOpen:
      break;
    case Command::kClose:
      closeConnection();
      break;
    case Command::kEnable:
      motors_ = c.value != 0 && !estop_;
      if (!motors_) set_v_ = set_w_ = 0.0;
      break;
    case Command::kSetO:
      x_mm_ = y_mm_ = th_ = 0.0;
      break;
    case Command::kVel:
      set_v_ = std::clamp(arg / 1000.0, -params_.max_linear_mps, params_.max_linear_mps);
      break;
    case Command::kRvel:
      set_w_ = std::clamp(arg * kDegToRad, -params_.max_angular_radps, params_.max_angular_radps);
      break;
    case Command::kVel2: {
      int l = 0, r = 0;
      arcos::vel2Wheels(c.value, l, r);
      const double left = l * arcos::kVel2MmPerUnit / 1000.0, right = r * arcos::kVel2MmPerUnit / 1000.0;
      set_v_ = std::clamp(0.5 * (left + right), -params_.max_linear_mps, params_.max_linear_mps);
      set_w_ =
          std::clamp((right - left) / params_.track_m, -params_.max_angular_radps, params_.max_angular_radps);
      break;
    }
    case Command::kStop:
    case Command::kEstop:
      set_v_ = set_w_ = 0.0;
      break;
    case Command::kHostBaud:
      if (const int b = arcos::baudOfHostBaudCode(c.value); b != 0) host_baud_ = b;
      break;
    default:
      break;  // known to ARCOS, not modelled: ignored as a controller without the accessory would
  }
}

void ArcosSimulator::trackPlant() {
  const ArcosPlantState p = plant_->state();
  if (!plant_seen_) {
    plant_seen_ = true;
    last_plant_ = p;
    return;
  }
  // The plant's odometry change, in its own frame at the last pose, applied
  // to the controller's counters: a swapped plant (the robot carried
  // elsewhere) shows no jump.
  const double dx = p.x_m - last_plant_.x_m, dy = p.y_m - last_plant_.y_m;
  const double c = std::cos(last_plant_.heading_rad), s = std::sin(last_plant_.heading_rad);
  const double fwd = c * dx + s * dy, left = -s * dx + c * dy;
  const double cc = std::cos(th_), sc = std::sin(th_);
  x_mm_ += 1000.0 * (cc * fwd - sc * left);
  y_mm_ += 1000.0 * (sc * fwd + cc * left);
  th_ += p.heading_rad - last_plant_.heading_rad;
  last_plant_ = p;
}

void ArcosSimulator::sendSip(std::int64_t /*now_ns*/) {
  const ArcosPlantState p = plant_->state();
  arcos::Sip sip;
  const bool moving = std::abs(p.left_mps) + std::abs(p.right_mps) > 1e-3;
  sip.type = moving ? 0x33 : 0x32;
  auto wrap15 = [](double mm) {
    const long v = std::lround(mm);
    return static_cast<std::uint16_t>(static_cast<unsigned long>(v) & 0x7FFFUL);
  };
  sip.x_raw = wrap15(x_mm_);
  sip.y_raw = wrap15(y_mm_);
  long th = std::lround(std::remainder(th_, kTwoPi) / kTwoPi * 4096.0);
  if (th >= 2048) th -= 4096;
  sip.th_raw = static_cast<std::int16_t>(th);
  sip.left_mm_s = static_cast<std::int16_t>(std::clamp(std::lround(p.left_mps * 1000.0), -32767L, 32767L));
  sip.right_mm_s = static_cast<std::int16_t>(std::clamp(std::lround(p.right_mps * 1000.0), -32767L, 32767L));
  sip.battery_dv = params_.battery_dv;
  const bool stalled = stalled_ || p.stalled;
  sip.stall_bumpers = stalled ? static_cast<std::uint16_t>(arcos::kStallLeft | arcos::kStallRight) : 0;
  sip.flags =
      static_cast<std::uint16_t>((motors_ ? arcos::kFlagMotorsOn : 0) | (estop_ ? arcos::kFlagEstop : 0));
  const std::size_t n = std::min(params_.sonars.size(), arcos::Sip::kMaxSonars);
  for (std::size_t i = 0; i < n; ++i) sip.sonars[i] = params_.sonars[i];
  sip.sonars_read = static_cast<std::uint8_t>(n);
  sip.sonar_count = sip.sonars_read;
  send(arcos::encodeSip(sip));
  ++counts_.sips;
}

void ArcosSimulator::step(std::int64_t now_ns) {
  now_ns_ = now_ns;
  if (master_ < 0) return;
  const bool silent = now_ns < silent_until_ns_;
  std::array<std::uint8_t, 512> buf{};
  for (int i = 0; i < 16; ++i) {
    const ssize_t n = ::read(master_, buf.data(), buf.size());
    if (n <= 0) break;     // EAGAIN, or EIO while no slave is open
    if (silent) continue;  // a broken cable: what the host says is lost too
    parser_.feed(buf.data(), static_cast<std::size_t>(n),
                 [&](const std::uint8_t* p, std::size_t size) { handle(p, size, now_ns); });
  }
  const auto& pc = parser_.counts();
  counts_.packets = pc.packets;
  counts_.bad_checksum = pc.bad_checksum;
  counts_.bad_length = pc.bad_length;
  counts_.garbage_bytes = pc.garbage_bytes;

  // §1 Watchdog: no command for ~2 s stops the robot until commands return.
  if (state_ == State::kOpen && !watchdog_tripped_ && now_ns - last_command_ns_ > params_.watchdog_ns) {
    watchdog_tripped_ = true;
    ++counts_.watchdog_stops;
    set_v_ = set_w_ = 0.0;
  }
  const bool drive = state_ == State::kOpen && motors_ && !estop_ && !stalled_ && !watchdog_tripped_;
  plant_->command(drive ? set_v_ : 0.0, drive ? set_w_ : 0.0, now_ns);
  plant_->advance(now_ns);
  own_plant_.setStalled(stalled_);
  trackPlant();

  if (state_ == State::kOpen && now_ns >= next_sip_ns_) {
    next_sip_ns_ += params_.sip_period_ns;
    if (next_sip_ns_ <= now_ns) next_sip_ns_ = now_ns + params_.sip_period_ns;
    if (!silent) sendSip(now_ns);
  }
  if (!silent) flushOut();
}

}  // namespace vigil::drivers::hw
