#pragma once
// A serial port in raw mode (termios cfmakeraw, 8N1, no flow control) opened
// O_NONBLOCK: read() and write() return at once with what the kernel had or
// took. Works the same on a pty slave (the ARCOS simulator) and a USB serial
// adapter (/dev/ttyUSBx). Nothing here allocates after open(): reopen() and
// the I/O calls are safe on the periodic path.
#include <cstddef>
#include <cstdint>
#include <string>

#include "vigil/dsp/expected.hpp"

namespace vigil::drivers::hw {

// Outcome of one non-blocking read/write: bytes moved (0: nothing now), or
// an errno (EIO: the other end hung up or the adapter was unplugged).
struct IoResult {
  std::size_t bytes = 0;
  int error = 0;
  bool ok() const { return error == 0; }
};

class SerialPort {
 public:
  SerialPort() = default;
  ~SerialPort() { close(); }
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  // Opens `path` raw at `baud` (one of the termios rates: 9600..115200 and
  // the usual others). The error names the device and the step.
  Expected<void> open(const std::string& path, int baud);
  // Closes and opens the same device again at `baud`; an errno, 0 on
  // success (no message: called from the periodic path).
  int reopen(int baud);
  void close();
  bool isOpen() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  const std::string& path() const { return path_; }
  int baud() const { return baud_; }

  // Changes the line rate of an open port (HOSTBAUD), after the output
  // already queued is sent; an errno, 0 on success.
  int setBaud(int baud);
  // Drops what arrived and was not read yet.
  void flushInput();

  IoResult read(std::uint8_t* buffer, std::size_t capacity);
  IoResult write(const std::uint8_t* data, std::size_t size);

  // Waits at most timeout_ms for input (poll): for configure(), never for
  // the periodic path. True when there is input (or a hang-up to read).
  bool waitReadable(int timeout_ms) const;

  // termios has its own speed constants; 0 when `baud` has none.
  static unsigned speedOf(int baud);

 private:
  int openRaw(int baud);  // errno, 0 on success

  int fd_ = -1;
  int baud_ = 0;
  std::string path_;
};

// Puts an open terminal file descriptor into raw mode at `baud` (also used
// for the simulator's pty master); an errno, 0 on success.
int makeRaw(int fd, int baud);

}  // namespace vigil::drivers::hw
