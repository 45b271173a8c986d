#include "vigil/drivers/hw/serial_port.hpp"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace vigil::drivers::hw {

unsigned SerialPort::speedOf(int baud) {
  switch (baud) {
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    default:
      return 0;
  }
}

int makeRaw(int fd, int baud) {
  termios t{};
  if (tcgetattr(fd, &t) != 0) return errno;
  cfmakeraw(&t);
  t.c_cflag |= CLOCAL | CREAD;  // no modem control lines, receiver on
  t.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | CRTSCTS);
  // VMIN 1 with O_NONBLOCK: "nothing yet" is EAGAIN, so that read() == 0
  // can only mean a hang-up (a pty whose master closed, an unplugged adapter).
  t.c_cc[VMIN] = 1;
  t.c_cc[VTIME] = 0;
  if (baud != 0) {
    const speed_t speed = SerialPort::speedOf(baud);
    if (speed == 0) return EINVAL;
    if (cfsetispeed(&t, speed) != 0 || cfsetospeed(&t, speed) != 0) return errno;
  }
  if (tcsetattr(fd, TCSANOW, &t) != 0) return errno;
  return 0;
}

int SerialPort::openRaw(int baud) {
  const int fd = ::open(path_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return errno;
  if (const int e = makeRaw(fd, baud); e != 0) {
    ::close(fd);
    return e;
  }
  tcflush(fd, TCIOFLUSH);  // nothing left over from before us
  fd_ = fd;
  baud_ = baud;
  return 0;
}

Expected<void> SerialPort::open(const std::string& path, int baud) {
  close();
  if (speedOf(baud) == 0) return makeError(path + ": open: unsupported baud rate " + std::to_string(baud));
  path_ = path;
  if (const int e = openRaw(baud); e != 0)
    return makeError(path + ": open raw at " + std::to_string(baud) + " baud: " + std::strerror(e));
  return {};
}

int SerialPort::reopen(int baud) {
  close();
  if (path_.empty()) return ENODEV;
  return openRaw(baud);
}

void SerialPort::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

int SerialPort::setBaud(int baud) {
  if (fd_ < 0) return EBADF;
  termios t{};
  if (tcgetattr(fd_, &t) != 0) return errno;
  const speed_t speed = speedOf(baud);
  if (speed == 0) return EINVAL;
  if (cfsetispeed(&t, speed) != 0 || cfsetospeed(&t, speed) != 0) return errno;
  // TCSADRAIN: the HOSTBAUD command itself still goes out at the old rate.
  if (tcsetattr(fd_, TCSADRAIN, &t) != 0) return errno;
  baud_ = baud;
  return 0;
}

void SerialPort::flushInput() {
  if (fd_ >= 0) tcflush(fd_, TCIFLUSH);
}

IoResult SerialPort::read(std::uint8_t* buffer, std::size_t capacity) {
  if (fd_ < 0) return {0, EBADF};
  const ssize_t n = ::read(fd_, buffer, capacity);
  if (n > 0) return {static_cast<std::size_t>(n), 0};
  if (n == 0) return {0, EIO};  // hung up (VMIN 1: no data would be EAGAIN)
  if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return {0, 0};
  return {0, errno};
}

IoResult SerialPort::write(const std::uint8_t* data, std::size_t size) {
  if (fd_ < 0) return {0, EBADF};
  const ssize_t n = ::write(fd_, data, size);
  if (n >= 0) return {static_cast<std::size_t>(n), 0};
  if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return {0, 0};
  return {0, errno};
}

bool SerialPort::waitReadable(int timeout_ms) const {
  if (fd_ < 0) return false;
  pollfd p{fd_, POLLIN, 0};
  return ::poll(&p, 1, timeout_ms) > 0;
}

}  // namespace vigil::drivers::hw
