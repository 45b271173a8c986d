#include "vigil/drivers/hw/pioneer_base.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <utility>

namespace vigil::drivers::hw {

namespace {

using arcos::Command;
constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr int kRestartsPerBaud = 3;  // wrong echoes at one baud before the next one
constexpr int kConfigurePollMs = 10;

std::uint64_t packCommand(std::int16_t linear_mm_s, std::int16_t angular_cdeg_s, std::uint32_t seq) {
  return (static_cast<std::uint64_t>(seq) << 32) |
         (static_cast<std::uint64_t>(static_cast<std::uint16_t>(linear_mm_s)) << 16) |
         static_cast<std::uint64_t>(static_cast<std::uint16_t>(angular_cdeg_s));
}

void copyName(std::array<char, 32>& to, const char*& p, const char* end) {
  std::size_t n = 0;
  while (p < end && *p != '\0') {
    if (n + 1 < to.size()) to[n++] = *p;
    ++p;
  }
  to[n] = '\0';
  if (p < end) ++p;  // the NUL
}

}  // namespace

PioneerBase::PioneerBase(PioneerParams params, const rtos::Clock& clock)
    : params_(std::move(params)), clock_(&clock) {}

PioneerBase::~PioneerBase() {
  shutdown();
}

bool PioneerBase::writeFrame(const arcos::Frame& f) {
  // A frame is at most 252 bytes; a serial port's output queue holds
  // kilobytes, so a partial write means the link is in trouble: the rest is
  // dropped and the controller's checksum rejects the fragment.
  const IoResult r = port_.write(f.data(), f.size);
  info_.bytes_written += r.bytes;
  return r.ok() && r.bytes == f.size;
}

// ---------------------------------------------------------------------------
// Handshake (§1 "Connection")

bool PioneerBase::startRound(std::int64_t now_ns) {
  const int baud = kBaudList[baud_index_ % kBaudList.size()];
  if (port_.reopen(baud) != 0) return false;  // device absent (unplugged): the next round tries again
  parser_.reset();
  info_.baud = baud;
  restarts_this_baud_ = 0;
  writeFrame(arcos::command(Command::kSync0));
  link_.store(Link::kSync0, std::memory_order_release);
  step_deadline_ns_ = now_ns + params_.sync_step_timeout_ns;
  return true;
}

void PioneerBase::onPacket(const std::uint8_t* payload, std::size_t size, std::int64_t now_ns) {
  const Link link = link_.load(std::memory_order_relaxed);
  if (link == Link::kLinked) {
    arcos::Sip sip;
    if (arcos::decodeSip(payload, size, sip)) onSip(sip, now_ns);
    return;  // other server packets (config, encoder...) are not ours to read
  }
  if (link == Link::kDown) return;
  const std::uint8_t expect = link == Link::kSync0 ? 0 : link == Link::kSync1 ? 1 : 2;
  const bool echo = payload[0] == expect && (expect == 2 || size == 1);
  if (!echo) {
    // Not the echo we wait for (a controller still open from before sends
    // SIPs): CLOSE once, flush, start again (§1, p2os).
    ++info_.sync_restarts;
    writeFrame(arcos::command(Command::kClose));
    port_.flushInput();
    parser_.reset();
    if (++restarts_this_baud_ > kRestartsPerBaud) {
      link_.store(Link::kDown, std::memory_order_release);  // the timeout moves to the next baud
      step_deadline_ns_ = now_ns;
      return;
    }
    writeFrame(arcos::command(Command::kSync0));
    link_.store(Link::kSync0, std::memory_order_release);
    step_deadline_ns_ = now_ns + params_.sync_step_timeout_ns;
    return;
  }
  if (expect < 2) {
    writeFrame(arcos::command(expect == 0 ? Command::kSync1 : Command::kSync2));
    link_.store(expect == 0 ? Link::kSync1 : Link::kSync2, std::memory_order_release);
    step_deadline_ns_ = now_ns + params_.sync_step_timeout_ns;
    return;
  }
  // SYNC2's reply: name, class, subclass, NUL-terminated.
  const char* p = reinterpret_cast<const char*>(payload + 1);
  const char* end = reinterpret_cast<const char*>(payload + size);
  copyName(info_.name, p, end);
  copyName(info_.robot_class, p, end);
  copyName(info_.subclass, p, end);
  established(now_ns);
}

void PioneerBase::established(std::int64_t now_ns) {
  writeFrame(arcos::command(Command::kOpen));
  writeFrame(arcos::command(Command::kPulse));
  // §1 Baud: the controller talks at the rate we found it at; HOSTBAUD
  // moves both ends to the configured one.
  if (port_.baud() != params_.baud && arcos::hostBaudCode(params_.baud) >= 0) {
    writeFrame(arcos::commandInt(Command::kHostBaud, arcos::hostBaudCode(params_.baud)));
    if (port_.setBaud(params_.baud) == 0) info_.baud = params_.baud;
  }
  if (configuring_ && params_.reset_odometry) writeFrame(arcos::command(Command::kSetO));
  if (motors_wanted_) writeFrame(arcos::commandInt(Command::kEnable, 1));
  ++info_.connects;
  rebase_ = true;
  unwrap_x_.reset();
  unwrap_y_.reset();
  unwrap_th_.reset();
  last_sip_ns_ = now_ns;  // the first SIP is due within 100 ms; the timeout counts from here
  last_write_ns_ = now_ns;
  command_seq_sent_ = static_cast<std::uint32_t>(command_word_.load(std::memory_order_acquire) >> 32);
  link_.store(Link::kLinked, std::memory_order_release);
}

// ---------------------------------------------------------------------------
// Lifecycle

Expected<void> PioneerBase::configure() {
  if (auto r = lifecycle_.checkConfigure("pioneer"); !r) return r;
  if (!(params_.command_rate_hz > 0.0 && params_.command_rate_hz <= 100.0))
    return makeError("pioneer " + params_.device + ": configure: command_rate_hz must be in (0, 100]");
  if (params_.link_timeout_ns <= 0 || arcos::hostBaudCode(params_.baud) < 0)
    return makeError("pioneer " + params_.device +
                     ": configure: link_timeout must be > 0 and baud one of 9600/19200/38400/57600/115200");
  if (auto r = port_.open(params_.device, kBaudList[0]); !r) return makeError("pioneer " + r.error().message);
  for (auto& f : failures_) f.store(0, std::memory_order_relaxed);
  info_ = {};
  rebase_ = true;
  base_x_m_ = base_y_m_ = base_th_ = 0.0;
  odometry_ = {};
  have_odometry_ = false;
  odo_valid_.store(false, std::memory_order_release);
  motors_wanted_ = false;
  configuring_ = true;
  // The handshake's own time line: advanced by what poll() waited, so that
  // the 200 ms steps hold whatever the injected clock does meanwhile (a
  // lockstep clock stands still during configure()).
  std::int64_t t = clock_->now();
  const std::size_t tries =
      kBaudList.size() * static_cast<std::size_t>(std::max(1, params_.configure_rounds));
  for (baud_index_ = 0; baud_index_ < tries && !linked(); ++baud_index_) {
    if (!startRound(t)) {
      configuring_ = false;
      port_.close();
      return makeError("pioneer " + params_.device + ": configure: cannot reopen the port");
    }
    while (link_.load(std::memory_order_relaxed) != Link::kLinked && t < step_deadline_ns_) {
      if (!port_.waitReadable(kConfigurePollMs)) {
        t += static_cast<std::int64_t>(kConfigurePollMs) * 1'000'000;
        continue;
      }
      t += 1'000'000;
      for (;;) {
        const IoResult r = port_.read(rx_.data(), rx_.size());
        if (!r.ok() || r.bytes == 0) break;
        parser_.feed(rx_.data(), r.bytes, [&](const std::uint8_t* p, std::size_t n) { onPacket(p, n, t); });
      }
    }
  }
  configuring_ = false;
  if (!linked()) {
    port_.close();
    return makeError(
        "pioneer " + params_.device +
        ": configure: no ARCOS controller answered SYNC0/1/2 at 9600/38400/19200/115200/57600 baud (" +
        std::to_string(info_.sync_restarts) + " wrong echoes)");
  }
  baud_index_ = 0;
  parser_errors_seen_ = parser_.errors();
  garbage_seen_ = parser_.counts().garbage_bytes;
  last_sip_ns_ = clock_->now();
  last_write_ns_ = last_sip_ns_;
  lifecycle_.commit(LifecycleState::kInactive);
  return {};
}

Expected<void> PioneerBase::activate() {
  if (auto r = lifecycle_.checkActivate("pioneer"); !r) return r;
  if (linked() && !writeFrame(arcos::commandInt(Command::kEnable, 1)))
    return makeError("pioneer " + params_.device + ": activate: ENABLE 1 not written");
  motors_wanted_ = true;
  command_word_.store(packCommand(0, 0, command_seq_sent_), std::memory_order_release);
  lifecycle_.commit(LifecycleState::kActive);
  return {};
}

Expected<void> PioneerBase::deactivate() {
  if (auto r = lifecycle_.checkDeactivate("pioneer"); !r) return r;
  if (linked()) {
    // Stop, then motors off; with the link down there is nothing to tell
    // (the controller's watchdog has stopped it).
    bool ok = params_.use_vel2 ? writeFrame(arcos::commandInt(Command::kVel2, 0))
                               : writeFrame(arcos::commandInt(Command::kVel, 0)) &&
                                     writeFrame(arcos::commandInt(Command::kRvel, 0));
    ok = writeFrame(arcos::commandInt(Command::kEnable, 0)) && ok;
    if (!ok) return makeError("pioneer " + params_.device + ": deactivate: stop / ENABLE 0 not written");
  }
  motors_wanted_ = false;
  lifecycle_.commit(LifecycleState::kInactive);
  return {};
}

void PioneerBase::shutdown() {
  if (!port_.isOpen()) return;
  if (linked()) {
    writeFrame(arcos::command(Command::kStop));
    // No tcdrain(): on a pty it would wait for the far end to read. The
    // bytes are queued in the kernel; close() lets a real port send them.
    writeFrame(arcos::command(Command::kClose));
  }
  port_.close();
  link_.store(Link::kDown, std::memory_order_release);
  motors_wanted_ = false;
  if (lifecycle_.state() != LifecycleState::kUnconfigured) lifecycle_.commit(LifecycleState::kUnconfigured);
}

// ---------------------------------------------------------------------------
// The control task's side

bool PioneerBase::send(const BaseCommand& c) {
  if (!lifecycle_.active() || !std::isfinite(c.linear_mps) || !std::isfinite(c.angular_radps)) {
    count(BaseFailure::kCommandRejected);
    return false;
  }
  const double v = std::clamp(c.linear_mps, -params_.max_linear_mps, params_.max_linear_mps);
  const double w = std::clamp(c.angular_radps, -params_.max_angular_radps, params_.max_angular_radps);
  const auto mm_s = static_cast<std::int16_t>(std::lround(v * 1000.0));
  const auto cdeg_s =
      static_cast<std::int16_t>(std::clamp(std::lround(w * kRadToDeg * 100.0), -32767L, 32767L));
  // One word: a sequence number (pending when it differs from the one sent)
  // and the set-point; compare-exchange so that two senders both count.
  std::uint64_t old = command_word_.load(std::memory_order_relaxed);
  while (!command_word_.compare_exchange_weak(
      old, packCommand(mm_s, cdeg_s, static_cast<std::uint32_t>(old >> 32) + 1U), std::memory_order_acq_rel,
      std::memory_order_relaxed)) {
  }
  return true;
}

bool PioneerBase::latestOdometry(BaseOdometry& out) const {
  if (!odo_valid_.load(std::memory_order_acquire)) return false;
  std::array<std::uint64_t, kOdometryWords> words{};
  for (;;) {
    const std::uint32_t s1 = odo_seq_.load(std::memory_order_acquire);
    if ((s1 & 1U) != 0) continue;  // the io task is mid-write (a few stores)
    // Acquire loads, no fence (ThreadSanitizer does not model fences): the
    // sequence is re-read after every word.
    for (std::size_t i = 0; i < kOdometryWords; ++i) words[i] = odo_words_[i].load(std::memory_order_acquire);
    if (odo_seq_.load(std::memory_order_relaxed) == s1) break;
  }
  std::memcpy(static_cast<void*>(&out), words.data(), sizeof(BaseOdometry));  // trivially copyable
  return true;
}

void PioneerBase::publish(const BaseOdometry& o) {
  std::array<std::uint64_t, kOdometryWords> words{};
  std::memcpy(words.data(), &o, sizeof(BaseOdometry));
  const std::uint32_t s = odo_seq_.load(std::memory_order_relaxed);
  odo_seq_.store(s + 1, std::memory_order_relaxed);
  // Release stores: a reader that sees any new word also sees the odd sequence.
  for (std::size_t i = 0; i < kOdometryWords; ++i) odo_words_[i].store(words[i], std::memory_order_release);
  odo_seq_.store(s + 2, std::memory_order_release);
  odo_valid_.store(true, std::memory_order_release);
}

BaseHealth PioneerBase::health() const {
  BaseHealth h;
  for (std::size_t i = 0; i < kBaseFailureKinds; ++i)
    h.failures[i] = failures_[i].load(std::memory_order_relaxed);
  if (lifecycle_.state() == LifecycleState::kUnconfigured || !linked()) {
    h.level = HealthLevel::kFailed;
  } else {
    BaseOdometry o;
    const bool have = latestOdometry(o);
    h.level = have && (o.estop || o.stalled) ? HealthLevel::kDegraded : HealthLevel::kOk;
  }
  return h;
}

PioneerLinkInfo PioneerBase::linkInfo() const {
  PioneerLinkInfo i = info_;
  i.parser = parser_.counts();
  return i;
}

// ---------------------------------------------------------------------------
// service(): the io task's side

void PioneerBase::onSip(const arcos::Sip& sip, std::int64_t now_ns) {
  ++info_.sips;
  last_sip_ns_ = now_ns;
  // §1: P3-AT under ARCOS (p3at-sh): distance and velocity factors 1.0.
  const double cx = unwrap_x_.update(sip.x_raw) / 1000.0;
  const double cy = unwrap_y_.update(sip.y_raw) / 1000.0;
  const double cth = unwrap_th_.update(sip.th_raw);
  if (rebase_) {
    // The first SIP after a (re)connect carries on from the pose published
    // last (zero at configure()): the controller's counters may have
    // restarted (power cycle, SETO) while the robot stood still.
    rebase_ = false;
    sip0_x_m_ = cx;
    sip0_y_m_ = cy;
    sip0_th_ = cth;
    base_x_m_ = odometry_.x_m;
    base_y_m_ = odometry_.y_m;
    base_th_ = odometry_.heading_rad;
  }
  // Our pose = base (+) (sip0^-1 (+) controller pose).
  const double dx = cx - sip0_x_m_, dy = cy - sip0_y_m_;
  const double c0 = std::cos(sip0_th_), s0 = std::sin(sip0_th_);
  const double lx = c0 * dx + s0 * dy, ly = -s0 * dx + c0 * dy;
  const double cb = std::cos(base_th_), sb = std::sin(base_th_);
  BaseOdometry o = odometry_;
  const double nx = base_x_m_ + cb * lx - sb * ly;
  const double ny = base_y_m_ + sb * lx + cb * ly;
  if (have_odometry_) o.distance_m += std::hypot(nx - odometry_.x_m, ny - odometry_.y_m);
  o.x_m = nx;
  o.y_m = ny;
  o.heading_rad = base_th_ + (cth - sip0_th_);
  o.stamp_ns = now_ns;
  const double left = sip.left_mm_s / 1000.0, right = sip.right_mm_s / 1000.0;
  o.linear_mps = 0.5 * (left + right);
  o.angular_radps = params_.track_m > 0.0 ? (right - left) / params_.track_m : 0.0;
  o.motors_enabled = sip.motorsOn();
  o.stalled = sip.stalled();
  o.estop = sip.estop();
  if (o.stalled && !was_stalled_) count(BaseFailure::kStall);
  if (o.estop && !was_estop_) count(BaseFailure::kEstop);
  was_stalled_ = o.stalled;
  was_estop_ = o.estop;
  odometry_ = o;
  have_odometry_ = true;
  publish(o);
}

void PioneerBase::linkLost(std::int64_t now_ns) {
  count(BaseFailure::kLinkTimeout);
  link_.store(Link::kDown, std::memory_order_release);
  port_.close();
  baud_index_ = 0;
  next_round_ns_ = now_ns;  // first reconnect round at once, then every reconnect_period
}

void PioneerBase::readInput(std::int64_t now_ns) {
  // Bounded: at most 8 reads a call (4 KiB; a SIP stream at 38400 baud is
  // ~400 bytes per 100 ms).
  for (int i = 0; i < 8 && port_.isOpen(); ++i) {
    const IoResult r = port_.read(rx_.data(), rx_.size());
    if (!r.ok()) {
      // EIO / hang-up: the adapter is gone or the pty's far end closed.
      if (link_.load(std::memory_order_relaxed) == Link::kLinked) {
        linkLost(now_ns);
      } else {
        port_.close();
        link_.store(Link::kDown, std::memory_order_release);
      }
      return;
    }
    if (r.bytes == 0) break;
    parser_.feed(rx_.data(), r.bytes, [&](const std::uint8_t* p, std::size_t n) { onPacket(p, n, now_ns); });
  }
  const std::uint64_t errors = parser_.errors() + parser_.counts().garbage_bytes;
  if (errors != parser_errors_seen_ + garbage_seen_) {
    // One count per service() call that saw bad input: a burst of garbage is
    // one protocol error, not hundreds.
    count(BaseFailure::kProtocolError);
  }
  parser_errors_seen_ = parser_.errors();
  garbage_seen_ = parser_.counts().garbage_bytes;
}

void PioneerBase::writeCommand(std::int64_t now_ns) {
  const std::uint64_t word = command_word_.load(std::memory_order_acquire);
  const auto seq = static_cast<std::uint32_t>(word >> 32);
  const auto period_ns = static_cast<std::int64_t>(1e9 / params_.command_rate_hz);
  if (lifecycle_.active() && seq != command_seq_sent_ && now_ns - last_command_write_ns_ >= period_ns) {
    const auto mm_s = static_cast<std::int16_t>((word >> 16) & 0xFFFFU);
    const auto cdeg_s = static_cast<std::int16_t>(word & 0xFFFFU);
    bool ok;
    if (params_.use_vel2) {
      const double w = cdeg_s / 100.0 * kDegToRad;
      const double half = 0.5 * w * params_.track_m * 1000.0;
      ok = writeFrame(arcos::commandInt(Command::kVel2, arcos::vel2Argument(mm_s - half, mm_s + half)));
    } else {
      // RVEL takes whole deg/s (§1): rounded to the nearest.
      ok = writeFrame(arcos::commandInt(Command::kVel, mm_s)) &&
           writeFrame(arcos::commandInt(Command::kRvel, static_cast<int>(std::lround(cdeg_s / 100.0))));
    }
    if (!ok) count(BaseFailure::kQueueFull);
    command_seq_sent_ = seq;
    last_command_write_ns_ = now_ns;
    last_write_ns_ = now_ns;
    return;
  }
  if (now_ns - last_write_ns_ >= params_.pulse_idle_ns) {
    // §1 Watchdog: ARIA's keep-alive when nothing else went out for 500 ms.
    writeFrame(arcos::command(Command::kPulse));
    last_write_ns_ = now_ns;
  }
}

void PioneerBase::service(std::int64_t now_ns) {
  if (lifecycle_.state() == LifecycleState::kUnconfigured) return;
  const Link link = link_.load(std::memory_order_relaxed);
  if (link == Link::kLinked) {
    readInput(now_ns);
    if (!linked()) return;
    if (now_ns - last_sip_ns_ > params_.link_timeout_ns) {
      // Silent: no SIP for the link timeout. The odometry stops advancing
      // (its stamp ages), so the safety task stops the robot.
      linkLost(now_ns);
      return;
    }
    writeCommand(now_ns);
    return;
  }
  // Reconnecting, in bounded steps: one reopen + SYNC0 per round, the
  // echoes handled as they come, a round ends at its step deadline.
  if (link == Link::kDown) {
    if (now_ns < next_round_ns_) return;
    next_round_ns_ = now_ns + params_.reconnect_period_ns;
    if (!startRound(now_ns)) ++baud_index_;
    return;
  }
  readInput(now_ns);
  if (linked()) return;
  if (now_ns > step_deadline_ns_) {
    ++baud_index_;  // no answer at this baud: the next round tries the next one
    link_.store(Link::kDown, std::memory_order_release);
    port_.close();
  }
}

}  // namespace vigil::drivers::hw
