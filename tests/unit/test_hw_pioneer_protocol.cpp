// ARCOS protocol (shared/docs/protocols.md §1): framing, checksum test
// vectors, the stream parser's resynchronisation and counts, command and
// SIP encoding/decoding, 15-bit and 4096-per-turn unwrapping.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "vigil/drivers/hw/arcos_protocol.hpp"

namespace arcos = vigil::drivers::hw::arcos;
using arcos::Command;

namespace {

std::vector<std::uint8_t> bytes(const arcos::Frame& f) {
  return {f.bytes.begin(), f.bytes.begin() + static_cast<std::ptrdiff_t>(f.size)};
}

struct Collected {
  std::vector<std::vector<std::uint8_t>> packets;
  void feed(arcos::PacketParser& p, const std::vector<std::uint8_t>& data) {
    p.feed(data.data(), data.size(),
           [&](const std::uint8_t* d, std::size_t n) { packets.emplace_back(d, d + n); });
  }
};

}  // namespace

TEST(ArcosProtocol, DocTestVectors) {
  using V = std::vector<std::uint8_t>;
  EXPECT_EQ(bytes(arcos::command(Command::kSync0)), (V{0xFA, 0xFB, 0x03, 0x00, 0x00, 0x00}));
  EXPECT_EQ(bytes(arcos::command(Command::kSync1)), (V{0xFA, 0xFB, 0x03, 0x01, 0x00, 0x01}));
  EXPECT_EQ(bytes(arcos::command(Command::kSync2)), (V{0xFA, 0xFB, 0x03, 0x02, 0x00, 0x02}));
  EXPECT_EQ(bytes(arcos::commandInt(Command::kEnable, 1)),
            (V{0xFA, 0xFB, 0x06, 0x04, 0x3B, 0x01, 0x00, 0x05, 0x3B}));
  EXPECT_EQ(bytes(arcos::commandInt(Command::kVel, 200)),
            (V{0xFA, 0xFB, 0x06, 0x0B, 0x3B, 0xC8, 0x00, 0xD3, 0x3B}));
  EXPECT_EQ(bytes(arcos::commandInt(Command::kRvel, -30)),
            (V{0xFA, 0xFB, 0x06, 0x15, 0x1B, 0x1E, 0x00, 0x33, 0x1B}));
}

TEST(ArcosProtocol, ChecksumOddLengthXorsTheLastByte) {
  const std::uint8_t p[3] = {0x12, 0x34, 0x56};
  EXPECT_EQ(arcos::checksum(p, 3), 0x1234 ^ 0x56);
  const std::uint8_t q[4] = {0xFF, 0xFF, 0x00, 0x02};  // 0xFFFF + 0x0002 keeps 16 bits
  EXPECT_EQ(arcos::checksum(q, 4), 0x0001);
}

TEST(ArcosProtocol, IntegerArgumentsClampAndDecode) {
  arcos::DecodedCommand c;
  const arcos::Frame f = arcos::commandInt(Command::kVel, -100000);
  ASSERT_TRUE(arcos::decodeCommand(f.payload(), f.payloadSize(), c));
  EXPECT_EQ(c.number, 11);
  EXPECT_EQ(c.arg, arcos::DecodedCommand::Arg::kInt);
  EXPECT_EQ(c.value, -32767);
  const arcos::Frame s = arcos::commandString(Command::kSay, "hello");
  ASSERT_TRUE(arcos::decodeCommand(s.payload(), s.payloadSize(), c));
  EXPECT_EQ(c.arg, arcos::DecodedCommand::Arg::kString);
  EXPECT_EQ(c.text, "hello");
  const std::uint8_t bad[3] = {11, 0x3B, 0x01};  // int argument cut short
  EXPECT_FALSE(arcos::decodeCommand(bad, 3, c));
  const std::uint8_t bad_string[4] = {15, 0x2B, 9, 'a'};
  EXPECT_FALSE(arcos::decodeCommand(bad_string, 4, c));
}

TEST(ArcosProtocol, Vel2PacksBothWheelsAndTheControllerRebuildsThem) {
  for (const auto& [l, r] : std::vector<std::pair<double, double>>{{200.0, -300.0},
                                                                   {-200.0, 300.0},
                                                                   {-2540.0, -2540.0},
                                                                   {2540.0, 0.0},
                                                                   {0.0, -20.0},
                                                                   {5000.0, -5000.0}}) {
    const int arg = arcos::vel2Argument(l, r);
    // Through the wire: the sign rule of int arguments.
    const arcos::Frame f = arcos::commandInt(Command::kVel2, arg);
    arcos::DecodedCommand c;
    ASSERT_TRUE(arcos::decodeCommand(f.payload(), f.payloadSize(), c));
    int lu = 0, ru = 0;
    arcos::vel2Wheels(c.value, lu, ru);
    EXPECT_EQ(lu, std::clamp(static_cast<int>(std::lround(l / 20.0)), -127, 127)) << l << "," << r;
    EXPECT_EQ(ru, std::clamp(static_cast<int>(std::lround(r / 20.0)), -127, 127)) << l << "," << r;
  }
}

TEST(ArcosProtocol, HostBaudCodes) {
  EXPECT_EQ(arcos::hostBaudCode(9600), 0);
  EXPECT_EQ(arcos::hostBaudCode(38400), 2);
  EXPECT_EQ(arcos::hostBaudCode(115200), 4);
  EXPECT_EQ(arcos::hostBaudCode(4800), -1);
  for (int code = 0; code < 5; ++code) EXPECT_EQ(arcos::hostBaudCode(arcos::baudOfHostBaudCode(code)), code);
}

TEST(ArcosParser, DeliversPacketsSplitAnywhere) {
  std::vector<std::uint8_t> stream;
  for (const auto& f : {arcos::command(Command::kSync0), arcos::commandInt(Command::kVel, 200),
                        arcos::commandString(Command::kSay, "abc")}) {
    const auto b = bytes(f);
    stream.insert(stream.end(), b.begin(), b.end());
  }
  for (std::size_t chunk = 1; chunk <= stream.size(); ++chunk) {
    arcos::PacketParser parser;
    Collected got;
    for (std::size_t i = 0; i < stream.size(); i += chunk)
      got.feed(parser, {stream.begin() + static_cast<std::ptrdiff_t>(i),
                        stream.begin() + static_cast<std::ptrdiff_t>(std::min(stream.size(), i + chunk))});
    ASSERT_EQ(got.packets.size(), 3U) << "chunk " << chunk;
    EXPECT_EQ(got.packets[1], (std::vector<std::uint8_t>{0x0B, 0x3B, 0xC8, 0x00}));
    EXPECT_EQ(parser.errors(), 0U);
    EXPECT_EQ(parser.counts().garbage_bytes, 0U);
  }
}

TEST(ArcosParser, ResynchronisesAfterGarbageBadChecksumBadLengthAndTruncation) {
  const auto vel = bytes(arcos::commandInt(Command::kVel, 200));
  std::vector<std::uint8_t> stream = {0x00, 0xFA, 0x13, 0x37};  // garbage, with a lone FA in it
  stream.insert(stream.end(), vel.begin(), vel.end());
  auto bad = vel;
  bad.back() ^= 0x01;  // wrong checksum
  stream.insert(stream.end(), bad.begin(), bad.end());
  stream.insert(stream.end(), {0xFA, 0xFB, 0xFF});            // length 255 > 249
  stream.insert(stream.end(), {0xFA, 0xFB, 0x02});            // length 2 < 3
  stream.insert(stream.end(), vel.begin(), vel.begin() + 5);  // truncated ...
  stream.insert(stream.end(), vel.begin(), vel.end());        // ... then a whole one
  arcos::PacketParser parser;
  Collected got;
  got.feed(parser, stream);
  ASSERT_EQ(got.packets.size(), 2U);  // the first and the last VEL
  EXPECT_EQ(parser.counts().packets, 2U);
  EXPECT_GE(parser.counts().bad_checksum, 2U);  // the flipped one, and the truncated one's frame
  EXPECT_EQ(parser.counts().bad_length, 2U);
  EXPECT_GE(parser.counts().garbage_bytes, 4U);
}

TEST(ArcosParser, APacketInsideARejectedFrameIsFound) {
  // A length byte claiming a long packet swallows a whole good packet and
  // more: the good one must still come out.
  const auto vel = bytes(arcos::commandInt(Command::kVel, 200));
  std::vector<std::uint8_t> stream = {0xFA, 0xFB, 0x20};
  for (int i = 0; i < 3; ++i) stream.insert(stream.end(), vel.begin(), vel.end());
  stream.resize(stream.size() + 40, 0x00);
  arcos::PacketParser parser;
  Collected got;
  got.feed(parser, stream);
  EXPECT_EQ(got.packets.size(), 3U);
  EXPECT_EQ(parser.counts().bad_checksum, 1U);
}

TEST(ArcosSip, EncodesAndDecodesEveryField) {
  arcos::Sip s;
  s.type = 0x33;
  s.x_raw = 0x7FF0;
  s.y_raw = 123;
  s.th_raw = -1024;
  s.left_mm_s = -250;
  s.right_mm_s = 300;
  s.battery_dv = 127;
  s.stall_bumpers = arcos::kStallRight;
  s.control = 77;
  s.flags = arcos::kFlagMotorsOn | arcos::kFlagEstop;
  s.compass = 45;
  s.sonars_read = 3;
  s.sonar_count = 3;
  s.sonars[0] = {0, 1500};
  s.sonars[1] = {4, 5000};
  s.sonars[2] = {7, 210};
  const arcos::Frame f = arcos::encodeSip(s);
  arcos::PacketParser parser;
  arcos::Sip d;
  int n = 0;
  parser.feed(f.data(), f.size, [&](const std::uint8_t* p, std::size_t size) {
    ASSERT_TRUE(arcos::decodeSip(p, size, d));
    ++n;
  });
  ASSERT_EQ(n, 1);
  EXPECT_EQ(d.type, 0x33);
  EXPECT_EQ(d.x_raw, 0x7FF0);
  EXPECT_EQ(d.y_raw, 123);
  EXPECT_EQ(d.th_raw, -1024);
  EXPECT_EQ(d.left_mm_s, -250);
  EXPECT_EQ(d.right_mm_s, 300);
  EXPECT_EQ(d.battery_dv, 127);
  EXPECT_TRUE(d.rightStall());
  EXPECT_FALSE(d.leftStall());
  EXPECT_TRUE(d.stalled());
  EXPECT_EQ(d.control, 77);
  EXPECT_TRUE(d.motorsOn());
  EXPECT_TRUE(d.estop());
  EXPECT_EQ(d.compass, 45);
  ASSERT_EQ(d.sonars_read, 3);
  EXPECT_EQ(d.sonars[1].number, 4);
  EXPECT_EQ(d.sonars[1].range_mm, 5000);
}

TEST(ArcosSip, ToleratesTruncatedSonarsAndRejectsShortOrForeignPackets) {
  arcos::Sip s;
  s.sonars_read = s.sonar_count = 4;
  const arcos::Frame f = arcos::encodeSip(s);
  std::vector<std::uint8_t> p(f.payload(), f.payload() + f.payloadSize());
  // The sonar count says 4 but only the first reading and a half are there.
  p.resize(arcos::kSipFixedBytes + 4);
  arcos::Sip d;
  ASSERT_TRUE(arcos::decodeSip(p.data(), p.size(), d));
  EXPECT_EQ(d.sonar_count, 4);
  EXPECT_EQ(d.sonars_read, 1);
  // A sonar count of 255 with nothing after it.
  p.resize(arcos::kSipFixedBytes);
  p[19] = 255;
  ASSERT_TRUE(arcos::decodeSip(p.data(), p.size(), d));
  EXPECT_EQ(d.sonars_read, 0);
  EXPECT_FALSE(arcos::decodeSip(p.data(), arcos::kSipFixedBytes - 1, d));
  p[0] = 0x20;  // not a SIP type
  EXPECT_FALSE(arcos::decodeSip(p.data(), p.size(), d));
  p[0] = 0x30;
  EXPECT_TRUE(arcos::decodeSip(p.data(), p.size(), d));
  p[0] = 0x34;
  EXPECT_TRUE(arcos::decodeSip(p.data(), p.size(), d));
}

TEST(ArcosUnwrap, PositionCounterWrapsBothWays) {
  arcos::PositionUnwrapper u;
  EXPECT_DOUBLE_EQ(u.update(0x7F00), 0x7F00);
  EXPECT_DOUBLE_EQ(u.update(0x0010), 0x7F00 + 0x110);         // forward over the 15-bit wrap
  EXPECT_DOUBLE_EQ(u.update(0x7FF0), 0x7F00 + 0x110 - 0x20);  // and back
  // Driving 100 m forward in 50 mm steps comes out as 100 m.
  arcos::PositionUnwrapper v;
  double mm = 0;
  for (int i = 0; i <= 2000; ++i) mm = v.update(static_cast<std::uint16_t>((i * 50) & 0x7FFF));
  EXPECT_DOUBLE_EQ(mm, 100000.0);
}

TEST(ArcosUnwrap, HeadingHasNoJumpAtPi) {
  arcos::HeadingUnwrapper h;
  double th = 0;
  // Three turns counter-clockwise in 100-unit steps, sent in [-2048, 2048).
  for (int i = 0; i <= 3 * 4096 / 100; ++i) {
    int raw = (i * 100) % 4096;
    if (raw >= 2048) raw -= 4096;
    th = h.update(static_cast<std::int16_t>(raw));
  }
  EXPECT_NEAR(th, (3 * 4096 / 100) * 100 * 2.0 * std::numbers::pi / 4096.0, 1e-9);
  EXPECT_NEAR(arcos::HeadingUnwrapper::kRadPerUnit, 0.001534, 1e-6);  // §1
}
