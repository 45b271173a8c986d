#pragma once
// A non-blocking SocketCAN CAN_RAW socket (protocols.md §5): opened on an
// interface with exact-ID receive filters and, optionally, every error
// frame; read and write never block (the fd is O_NONBLOCK and every call is
// MSG_DONTWAIT), and report what happened as a plain status for the
// periodic path (no strings, no exceptions).
#include <linux/can.h>

#include <cstdint>
#include <span>
#include <string>

#include "vigil/dsp/expected.hpp"

namespace vigil::drivers::hw {

class CanSocket {
 public:
  enum class Io : std::uint8_t {
    kOk,          // one frame read / queued
    kWouldBlock,  // read: nothing pending; write: EAGAIN (socket send buffer full)
    kNoBuffers,   // write: ENOBUFS (the interface's transmit queue is full)
    kDown,        // ENETDOWN / ENXIO / ENODEV: the interface is down or gone
    kError,       // anything else (errno in lastErrno())
  };

  CanSocket() = default;
  ~CanSocket() { close(); }
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;

  // socket(PF_CAN, SOCK_RAW, CAN_RAW), SIOCGIFINDEX, CAN_RAW_FILTER for
  // `ids` (standard IDs, exact match), CAN_RAW_ERR_FILTER = CAN_ERR_MASK
  // when `error_frames`, bind. `owner` names the device in the error line.
  Expected<void> open(const std::string& owner, const std::string& interface, std::span<const canid_t> ids,
                      bool error_frames);
  void close();
  bool isOpen() const { return fd_ >= 0; }
  int fd() const { return fd_; }

  Io read(can_frame& frame);
  Io write(const can_frame& frame);
  int lastErrno() const { return last_errno_; }

 private:
  Io classify(int error);
  int fd_ = -1;
  int last_errno_ = 0;
};

}  // namespace vigil::drivers::hw
