// libFuzzer target: arbitrary bytes through the ARCOS stream parser
// (shared/docs/protocols.md §1), every packet it delivers through the SIP
// and command decoders, the SIP re-encoded and parsed again (it must come
// back equal), and the position/heading unwrappers fed the decoded fields.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "vigil/drivers/hw/arcos_protocol.hpp"

namespace arcos = vigil::drivers::hw::arcos;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  arcos::PacketParser parser;
  arcos::PositionUnwrapper ux, uy;
  arcos::HeadingUnwrapper uth;
  std::size_t delivered = 0;
  auto check = [&](const std::uint8_t* p, std::size_t n) {
    ++delivered;
    if (n == 0 || n > arcos::kMaxPayload) std::abort();  // framing bounds
    arcos::DecodedCommand c;
    if (arcos::decodeCommand(p, n, c) && c.arg == arcos::DecodedCommand::Arg::kString &&
        c.text.size() > n)
      std::abort();
    arcos::Sip sip;
    if (!arcos::decodeSip(p, n, sip)) return;
    if (sip.sonars_read > sip.sonar_count || sip.sonars_read > arcos::Sip::kMaxSonars) std::abort();
    ux.update(sip.x_raw);
    uy.update(sip.y_raw);
    uth.update(sip.th_raw);
    // Round trip: what we decode, we encode to the same fields.
    const arcos::Frame f = arcos::encodeSip(sip);
    arcos::PacketParser again;
    int n_again = 0;
    again.feed(f.data(), f.size, [&](const std::uint8_t* q, std::size_t m) {
      arcos::Sip back;
      if (!arcos::decodeSip(q, m, back)) std::abort();
      if (back.x_raw != sip.x_raw || back.th_raw != sip.th_raw || back.flags != sip.flags ||
          back.sonars_read != sip.sonars_read)
        std::abort();
      ++n_again;
    });
    if (n_again != 1) std::abort();
  };
  // Whole, then split in two at a point the input chooses: the parser's
  // state must carry across feed() calls.
  parser.feed(data, size, check);
  const std::size_t whole = delivered;
  arcos::PacketParser split;
  delivered = 0;
  const std::size_t cut = size > 0 ? data[0] % (size + 1) : 0;
  split.feed(data, cut, check);
  split.feed(data + cut, size - cut, check);
  if (delivered != whole) std::abort();
  return 0;
}
