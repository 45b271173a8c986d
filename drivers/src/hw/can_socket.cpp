#include "vigil/drivers/hw/can_socket.hpp"

#include <fcntl.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>

namespace vigil::drivers::hw {

namespace {
Error failure(const std::string& owner, const std::string& interface, const char* step, int error) {
  return makeError(owner + " " + interface + ": " + step + ": " + std::strerror(error));
}
}  // namespace

Expected<void> CanSocket::open(const std::string& owner, const std::string& interface,
                               std::span<const canid_t> ids, bool error_frames) {
  close();
  if (interface.empty() || interface.size() >= IFNAMSIZ) {
    return makeError(owner + ": CAN interface name '" + interface + "' is empty or too long");
  }
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) {
    const int error = errno;
    return makeError(owner + " " + interface + ": socket(PF_CAN): " + std::strerror(error) +
                     (error == EAFNOSUPPORT ? " (this kernel has no CAN: run in the kernel test VM)" : ""));
  }
  ifreq request{};
  std::memcpy(request.ifr_name, interface.c_str(), interface.size() + 1);
  if (::ioctl(fd, SIOCGIFINDEX, &request) < 0) {
    const int error = errno;
    ::close(fd);
    return failure(owner, interface, "SIOCGIFINDEX", error);
  }
  // Exact standard IDs: the mask includes EFF and RTR so that an extended
  // or remote frame with the same low bits does not pass (§5).
  std::array<can_filter, 16> filters{};
  if (ids.size() > filters.size()) {
    ::close(fd);
    return makeError(owner + " " + interface + ": too many receive IDs");
  }
  for (std::size_t i = 0; i < ids.size(); ++i) {
    filters[i].can_id = ids[i];
    filters[i].can_mask = CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_SFF_MASK;
  }
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, filters.data(),
                   static_cast<socklen_t>(ids.size() * sizeof(can_filter))) < 0) {
    const int error = errno;
    ::close(fd);
    return failure(owner, interface, "CAN_RAW_FILTER", error);
  }
  const can_err_mask_t error_mask = error_frames ? CAN_ERR_MASK : 0;
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &error_mask, sizeof(error_mask)) < 0) {
    const int error = errno;
    ::close(fd);
    return failure(owner, interface, "CAN_RAW_ERR_FILTER", error);
  }
  sockaddr_can address{};
  address.can_family = AF_CAN;
  address.can_ifindex = request.ifr_ifindex;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) < 0) {
    const int error = errno;
    ::close(fd);
    return failure(owner, interface, "bind", error);
  }
  fd_ = fd;
  return {};
}

void CanSocket::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

CanSocket::Io CanSocket::classify(int error) {
  last_errno_ = error;
  switch (error) {
    case EAGAIN:
      return Io::kWouldBlock;
    case ENOBUFS:
      return Io::kNoBuffers;
    case ENETDOWN:
    case ENXIO:
    case ENODEV:
      return Io::kDown;
    default:
      return Io::kError;
  }
}

CanSocket::Io CanSocket::read(can_frame& frame) {
  if (fd_ < 0) return classify(EBADF);
  const ssize_t got = ::recv(fd_, &frame, sizeof(frame), MSG_DONTWAIT);
  if (got < 0) return classify(errno);
  if (static_cast<std::size_t>(got) != sizeof(frame)) return classify(EPROTO);  // CAN FD or truncated
  return Io::kOk;
}

CanSocket::Io CanSocket::write(const can_frame& frame) {
  if (fd_ < 0) return classify(EBADF);
  const ssize_t sent = ::send(fd_, &frame, sizeof(frame), MSG_DONTWAIT);
  if (sent < 0) return classify(errno);
  if (static_cast<std::size_t>(sent) != sizeof(frame)) return classify(EPROTO);
  return Io::kOk;
}

}  // namespace vigil::drivers::hw
