#include "vigil/drivers/hw/arcos_protocol.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace vigil::drivers::hw::arcos {

namespace {

std::uint8_t lo(unsigned v) {
  return static_cast<std::uint8_t>(v & 0xFFU);
}
std::uint8_t hi(unsigned v) {
  return static_cast<std::uint8_t>((v >> 8) & 0xFFU);
}
std::uint16_t le16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
std::int16_t le16s(const std::uint8_t* p) {
  return static_cast<std::int16_t>(le16(p));
}
void put16(std::uint8_t*& p, unsigned v) {
  *p++ = lo(v);
  *p++ = hi(v);
}

}  // namespace

std::uint16_t checksum(const std::uint8_t* payload, std::size_t size) {
  // §1: ARIA's ArRobotPacket::calcCheckSum (p2os's Check() mis-parenthesises).
  unsigned sum = 0;
  std::size_t i = 0;
  for (; i + 1 < size; i += 2) {
    sum += (static_cast<unsigned>(payload[i]) << 8) | payload[i + 1];
    sum &= 0xFFFFU;
  }
  if (i < size) sum ^= payload[i];
  return static_cast<std::uint16_t>(sum & 0xFFFFU);
}

Frame frame(const std::uint8_t* payload, std::size_t size) {
  Frame f;
  size = std::min(size, kMaxPayload);
  if (size == 0) return f;
  f.bytes[0] = kHeader0;
  f.bytes[1] = kHeader1;
  f.bytes[2] = static_cast<std::uint8_t>(size + 2);
  std::memcpy(f.bytes.data() + 3, payload, size);
  const std::uint16_t ck = checksum(payload, size);
  f.bytes[3 + size] = hi(ck);
  f.bytes[4 + size] = lo(ck);
  f.size = size + 5;
  return f;
}

Frame command(Command cmd) {
  const std::uint8_t p[1] = {static_cast<std::uint8_t>(cmd)};
  return frame(p, 1);
}

Frame commandInt(Command cmd, int value) {
  // §1: [cmd, 0x3B, |v| LSB, |v| MSB], 0x1B for v < 0.
  const unsigned magnitude = static_cast<unsigned>(std::min(std::abs(std::max(value, -32767)), 32767));
  const std::uint8_t p[4] = {static_cast<std::uint8_t>(cmd), value < 0 ? kArgNegInt : kArgInt, lo(magnitude),
                             hi(magnitude)};
  return frame(p, 4);
}

Frame commandString(Command cmd, std::string_view text) {
  // §1: 0x2B, len, chars (<= 199).
  std::array<std::uint8_t, 3 + kMaxStringArg> p{};
  const std::size_t n = std::min(text.size(), kMaxStringArg);
  p[0] = static_cast<std::uint8_t>(cmd);
  p[1] = kArgString;
  p[2] = static_cast<std::uint8_t>(n);
  std::memcpy(p.data() + 3, text.data(), n);
  return frame(p.data(), n + 3);
}

int vel2Argument(double left_mm_s, double right_mm_s) {
  auto units = [](double mm_s) {
    if (!std::isfinite(mm_s)) return 0;
    // +-127: the controller casts each half to int8, and -128 in the high
    // byte would need a magnitude of 32768, which the int argument lacks.
    return static_cast<int>(std::clamp(std::lround(mm_s / kVel2MmPerUnit), -127L, 127L));
  };
  const unsigned u = ((static_cast<unsigned>(units(left_mm_s)) & 0xFFU) << 8) |
                     (static_cast<unsigned>(units(right_mm_s)) & 0xFFU);
  return static_cast<std::int16_t>(u);  // the 16-bit word as a signed int (sign rule of §1)
}

void vel2Wheels(int argument, int& left_units, int& right_units) {
  // The controller's rebuild (§1): left = (int8)(v >> 8), right = (int8)v,
  // with v the 16-bit two's complement of the signed argument.
  const unsigned v = static_cast<unsigned>(argument) & 0xFFFFU;
  left_units = static_cast<std::int8_t>(static_cast<std::uint8_t>(v >> 8));
  right_units = static_cast<std::int8_t>(static_cast<std::uint8_t>(v & 0xFFU));
}

int hostBaudCode(int baud) {
  switch (baud) {
    case 9600:
      return 0;
    case 19200:
      return 1;
    case 38400:
      return 2;
    case 57600:
      return 3;
    case 115200:
      return 4;
    default:
      return -1;
  }
}

int baudOfHostBaudCode(int code) {
  static constexpr int kBauds[] = {9600, 19200, 38400, 57600, 115200};
  return code >= 0 && code < 5 ? kBauds[code] : 0;
}

bool decodeCommand(const std::uint8_t* payload, std::size_t size, DecodedCommand& out) {
  if (size == 0) return false;
  out = {};
  out.number = payload[0];
  if (size == 1) return true;
  const std::uint8_t type = payload[1];
  if (type == kArgInt || type == kArgNegInt) {
    if (size < 4) return false;
    const int magnitude = le16(payload + 2);
    out.arg = DecodedCommand::Arg::kInt;
    out.value = type == kArgInt ? magnitude : -magnitude;
    return true;
  }
  if (type == kArgString) {
    if (size < 3 || static_cast<std::size_t>(payload[2]) > size - 3) return false;
    out.arg = DecodedCommand::Arg::kString;
    out.text = std::string_view(reinterpret_cast<const char*>(payload + 3), payload[2]);
    return true;
  }
  return false;
}

// ---------------------------------------------------------------------------
// PacketParser

PacketParser::Step PacketParser::examine() {
  if (fill_ >= 1 && buf_[0] != kHeader0) return Step::kReject;
  if (fill_ >= 2 && buf_[1] != kHeader1) return Step::kReject;
  if (fill_ < 3) return Step::kNeedMore;
  const std::size_t n = buf_[2];
  if (n < kMinLengthByte || n > kMaxLengthByte) {
    ++counts_.bad_length;
    framed_reject_ = true;
    return Step::kReject;
  }
  if (fill_ < n + 3) return Step::kNeedMore;
  const std::size_t payload = n - 2;
  const auto sent = static_cast<std::uint16_t>((buf_[3 + payload] << 8) | buf_[4 + payload]);
  if (checksum(buf_.data() + 3, payload) != sent) {
    ++counts_.bad_checksum;
    framed_reject_ = true;
    return Step::kReject;
  }
  ++counts_.packets;
  return Step::kPacket;
}

void PacketParser::drop(std::size_t n) {
  n = std::min(n, fill_);
  std::memmove(buf_.data(), buf_.data() + n, fill_ - n);
  fill_ -= n;
}

void PacketParser::resync() {
  // Restart at the next FA after the first byte held: a packet that began
  // inside a rejected one (a truncated packet's successor) is found again.
  std::size_t i = 1;
  while (i < fill_ && buf_[i] != kHeader0) ++i;
  if (!framed_reject_) counts_.garbage_bytes += i;
  framed_reject_ = false;
  drop(i);
}

// ---------------------------------------------------------------------------
// SIP

bool isSipType(std::uint8_t type) {
  return type >= 0x30 && type <= 0x34;
}

bool decodeSip(const std::uint8_t* p, std::size_t size, Sip& out) {
  if (size < kSipFixedBytes || !isSipType(p[0])) return false;
  out.type = p[0];
  out.x_raw = static_cast<std::uint16_t>(le16(p + 1) & 0x7FFFU);
  out.y_raw = static_cast<std::uint16_t>(le16(p + 3) & 0x7FFFU);
  out.th_raw = le16s(p + 5);
  out.left_mm_s = le16s(p + 7);
  out.right_mm_s = le16s(p + 9);
  out.battery_dv = p[11];
  out.stall_bumpers = le16(p + 12);
  out.control = le16s(p + 14);
  out.flags = le16(p + 16);
  out.compass = p[18];
  out.sonar_count = p[19];
  std::size_t at = kSipFixedBytes;
  std::uint8_t read = 0;
  for (std::size_t k = 0; k < out.sonar_count && at + 3 <= size && read < Sip::kMaxSonars; ++k) {
    out.sonars[read++] = {p[at], le16(p + at + 1)};
    at += 3;
  }
  out.sonars_read = read;
  return true;
}

Frame encodeSip(const Sip& s) {
  std::array<std::uint8_t, kMaxPayload> buf{};
  std::uint8_t* p = buf.data();
  *p++ = s.type;
  put16(p, s.x_raw & 0x7FFFU);
  put16(p, s.y_raw & 0x7FFFU);
  put16(p, static_cast<std::uint16_t>(s.th_raw));
  put16(p, static_cast<std::uint16_t>(s.left_mm_s));
  put16(p, static_cast<std::uint16_t>(s.right_mm_s));
  *p++ = s.battery_dv;
  put16(p, s.stall_bumpers);
  put16(p, static_cast<std::uint16_t>(s.control));
  put16(p, s.flags);
  *p++ = s.compass;
  const std::uint8_t n = std::min<std::uint8_t>(s.sonars_read, Sip::kMaxSonars);
  *p++ = n;
  for (std::uint8_t k = 0; k < n; ++k) {
    *p++ = s.sonars[k].number;
    put16(p, s.sonars[k].range_mm);
  }
  // GRIP_STATE, ANPORT, ANALOG, DIGIN, DIGOUT, BATTERYX10, CHARGESTATE,
  // ROTVEL: sent by ARCOS after the sonars, ignored by the decoder.
  for (int k = 0; k < 5; ++k) *p++ = 0;
  put16(p, static_cast<unsigned>(s.battery_dv) * 10U);
  *p++ = 0;
  put16(p, 0);
  return frame(buf.data(), static_cast<std::size_t>(p - buf.data()));
}

// ---------------------------------------------------------------------------
// Unwrapping

double PositionUnwrapper::update(std::uint16_t raw) {
  raw &= 0x7FFFU;
  if (!started_) {
    started_ = true;
    total_ = raw;
  } else {
    int step = static_cast<int>(raw) - static_cast<int>(last_);
    // §1: a step beyond +-0x1000 is the 15-bit counter wrapping.
    if (step > 0x1000) step -= 0x8000;
    if (step < -0x1000) step += 0x8000;
    total_ += step;
  }
  last_ = raw;
  return static_cast<double>(total_);
}

double HeadingUnwrapper::update(std::int16_t raw) {
  const int r = raw;
  if (!started_) {
    started_ = true;
    total_ = r;
  } else {
    // The shortest way round a 4096-unit circle.
    int step = (r - last_) % 4096;
    if (step >= 2048) step -= 4096;
    if (step < -2048) step += 4096;
    total_ += step;
  }
  last_ = r;
  return static_cast<double>(total_) * kRadPerUnit;
}

}  // namespace vigil::drivers::hw::arcos
