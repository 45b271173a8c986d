#pragma once
// The ARCOS serial protocol of the Pioneer P3-AT (shared/docs/protocols.md
// §1), as pure functions: framing and checksum, an incremental stream parser,
// command encoders and decoders, the SIP (server information packet) encoder
// and decoder, and the 15-bit position / 4096-per-turn heading unwrapping.
// No I/O, no clock, no heap: the driver (pioneer_base) and the controller
// simulator (arcos_simulator) are both built on it, and the fuzzer feeds it.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace vigil::drivers::hw::arcos {

// §1 framing: FA FB N payload... ckH ckL; N counts the payload and the two
// checksum bytes. ARIA allows N up to 249; a packet has at least one payload
// byte (the command or the SIP type).
constexpr std::uint8_t kHeader0 = 0xFA;
constexpr std::uint8_t kHeader1 = 0xFB;
constexpr std::size_t kMaxLengthByte = 249;
constexpr std::size_t kMinLengthByte = 3;
constexpr std::size_t kMaxPayload = kMaxLengthByte - 2;
constexpr std::size_t kMaxFrame = kMaxLengthByte + 3;
constexpr std::size_t kMaxStringArg = 199;

// §1 command numbers. 0/1/2 are SYNC0/1/2 before the connection and
// PULSE/OPEN/CLOSE after it.
enum class Command : std::uint8_t {
  kPulse = 0,
  kSync0 = 0,
  kOpen = 1,
  kSync1 = 1,
  kClose = 2,
  kSync2 = 2,
  kEnable = 4,
  kSetA = 5,
  kSetV = 6,
  kSetO = 7,
  kMove = 8,
  kRotate = 9,
  kSetRv = 10,
  kVel = 11,
  kHead = 12,
  kDHead = 13,
  kSay = 15,
  kConfig = 18,
  kEncoder = 19,
  kRvel = 21,
  kSetRa = 23,
  kSonar = 28,
  kStop = 29,
  kDigOut = 30,
  kVel2 = 32,
  kHostBaud = 50,
  kEstop = 55,
};

// Argument type bytes (§1): positive int, negative int, string.
constexpr std::uint8_t kArgInt = 0x3B;
constexpr std::uint8_t kArgNegInt = 0x1B;
constexpr std::uint8_t kArgString = 0x2B;

// ARIA's checksum over the payload: big-endian 16-bit word sums, & 0xFFFF,
// an odd last byte XORed in.
std::uint16_t checksum(const std::uint8_t* payload, std::size_t size);

// One whole frame, header to checksum.
struct Frame {
  std::array<std::uint8_t, kMaxFrame> bytes{};
  std::size_t size = 0;
  const std::uint8_t* data() const { return bytes.data(); }
  // The payload (without header, length and checksum).
  const std::uint8_t* payload() const { return bytes.data() + 3; }
  std::size_t payloadSize() const { return size >= 5 ? size - 5 : 0; }
};

// Frames `payload` (1..kMaxPayload bytes; longer is cut to kMaxPayload, empty
// gives an empty frame).
Frame frame(const std::uint8_t* payload, std::size_t size);
// A command without argument (SYNC, PULSE, OPEN, CLOSE, SETO, STOP, ESTOP).
Frame command(Command cmd);
// A command with an integer argument: |value| clamped to 32767, the sign in
// the argument type byte.
Frame commandInt(Command cmd, int value);
// A command with a string argument (at most kMaxStringArg characters).
Frame commandString(Command cmd, std::string_view text);

// §1 VEL2: each wheel round(mm/s / 20), packed as (left << 8) | (right & 0xFF)
// and sent as a signed int. Clamped to +-127 (the doc's +-128 does not
// survive the controller's int8 cast and the 15-bit magnitude).
int vel2Argument(double left_mm_s, double right_mm_s);
void vel2Wheels(int argument, int& left_units, int& right_units);  // units of 20 mm/s
constexpr double kVel2MmPerUnit = 20.0;

// §1 HOSTBAUD codes.
int hostBaudCode(int baud);        // -1 when not one of 9600/19200/38400/57600/115200
int baudOfHostBaudCode(int code);  // 0 when unknown

// A command packet as the controller reads it.
struct DecodedCommand {
  enum class Arg : std::uint8_t { kNone, kInt, kString };
  std::uint8_t number = 0;
  Arg arg = Arg::kNone;
  int value = 0;          // kInt
  std::string_view text;  // kString: points into the payload given
};
// False when the payload is not a well-formed command (an argument type byte
// with too few bytes after it, a string longer than its payload).
bool decodeCommand(const std::uint8_t* payload, std::size_t size, DecodedCommand& out);

// Incremental stream parser: feed it whatever read() returned. It finds
// FA FB, checks the length and the checksum and hands each good payload to
// the sink; after garbage or a bad packet it resynchronises on the next
// FA FB (also one inside the bytes it just rejected, so a truncated packet
// costs only itself).
class PacketParser {
 public:
  struct Counts {
    std::uint64_t packets = 0;        // good packets delivered
    std::uint64_t bad_checksum = 0;   // framed but the checksum disagreed
    std::uint64_t bad_length = 0;     // a length byte outside [3, 249]
    std::uint64_t garbage_bytes = 0;  // bytes skipped outside any frame
  };

  // sink(const std::uint8_t* payload, std::size_t size) per good packet.
  template <typename Sink>
  void feed(const std::uint8_t* data, std::size_t size, Sink&& sink) {
    for (std::size_t i = 0; i < size; ++i) push(data[i], sink);
  }
  void reset() { fill_ = 0; }
  const Counts& counts() const { return counts_; }
  std::uint64_t errors() const { return counts_.bad_checksum + counts_.bad_length; }

 private:
  template <typename Sink>
  void push(std::uint8_t b, Sink& sink) {
    buf_[fill_++] = b;
    while (fill_ > 0) {
      const Step s = examine();
      if (s == Step::kNeedMore) return;
      if (s == Step::kPacket) {
        const std::size_t length = buf_[2];
        sink(static_cast<const std::uint8_t*>(buf_.data() + 3), length - 2);
        drop(length + 3);  // bytes after it (held since a rejected frame) are examined next
        continue;
      }
      // kReject: rescan what we hold after its first byte.
      resync();
    }
  }
  enum class Step : std::uint8_t { kNeedMore, kPacket, kReject };
  Step examine();
  void resync();
  void drop(std::size_t n);

  std::array<std::uint8_t, kMaxFrame> buf_{};
  std::size_t fill_ = 0;
  bool framed_reject_ = false;  // the last reject was a frame (bad length/checksum), not garbage
  Counts counts_{};
};

// §1 SIP, decoded. Raw fields as sent; helpers for the flags.
struct SonarReading {
  std::uint8_t number = 0;
  std::uint16_t range_mm = 0;
};
struct Sip {
  static constexpr std::size_t kMaxSonars = 32;
  std::uint8_t type = 0x32;
  std::uint16_t x_raw = 0;  // mm, 15 bits
  std::uint16_t y_raw = 0;  // mm, 15 bits
  std::int16_t th_raw = 0;  // 4096 per turn
  std::int16_t left_mm_s = 0;
  std::int16_t right_mm_s = 0;
  std::uint8_t battery_dv = 0;  // tenths of a volt
  std::uint16_t stall_bumpers = 0;
  std::int16_t control = 0;
  std::uint16_t flags = 0;
  std::uint8_t compass = 0;
  std::uint8_t sonar_count = 0;  // as sent
  std::uint8_t sonars_read = 0;  // complete readings present (<= kMaxSonars)
  std::array<SonarReading, kMaxSonars> sonars{};

  bool motorsOn() const { return (flags & 0x0001U) != 0; }
  bool estop() const { return (flags & 0x0020U) != 0; }  // bit5 (ARIA)
  bool leftStall() const { return (stall_bumpers & 0x0001U) != 0; }
  bool rightStall() const { return (stall_bumpers & 0x0100U) != 0; }
  bool stalled() const { return leftStall() || rightStall(); }
};
constexpr std::uint16_t kFlagMotorsOn = 0x0001;
constexpr std::uint16_t kFlagEstop = 0x0020;
constexpr std::uint16_t kStallLeft = 0x0001;
constexpr std::uint16_t kStallRight = 0x0100;
constexpr std::size_t kSipFixedBytes = 20;  // type .. sonar count

// 0x30-0x34 (0x32 stopped, 0x33 moving).
bool isSipType(std::uint8_t type);
// False when the payload is not a SIP or shorter than its fixed part.
// Sonar readings beyond the payload are not read (sonars_read says how many
// were); fields after the sonars are ignored.
bool decodeSip(const std::uint8_t* payload, std::size_t size, Sip& out);
// The controller's side: a SIP frame (type, fixed fields, the sonars, then
// the timer/analog/digin/digout bytes ARCOS sends after them, zero here).
Frame encodeSip(const Sip& sip);

// 15-bit position counter -> continuous mm (§1: a step beyond +-0x1000 is a
// wrap).
class PositionUnwrapper {
 public:
  double update(std::uint16_t raw);  // mm since the first sample (first sample = its raw value)
  void reset() { started_ = false; }

 private:
  bool started_ = false;
  std::uint16_t last_ = 0;
  std::int64_t total_ = 0;
};

// THPOS (4096 per turn) -> continuous radians, no jump at +-pi.
class HeadingUnwrapper {
 public:
  static constexpr double kRadPerUnit = 6.283185307179586 / 4096.0;
  double update(std::int16_t raw);
  void reset() { started_ = false; }

 private:
  bool started_ = false;
  int last_ = 0;
  std::int64_t total_ = 0;
};

}  // namespace vigil::drivers::hw::arcos
