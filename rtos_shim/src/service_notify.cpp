#include "vigil/rtos/service_notify.hpp"

#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <utility>

namespace vigil::rtos {

namespace {

// A decimal without sign or junk ("" and "12x" are refused).
bool parseDecimal(const char* text, std::uint64_t& out) {
  if (text == nullptr || *text == '\0') return false;
  const char* end = text + std::strlen(text);
  const auto [ptr, ec] = std::from_chars(text, end, out);
  return ec == std::errc() && ptr == end;
}

}  // namespace

ServiceNotifier ServiceNotifier::fromEnvironment() {
  const char* socket = std::getenv("NOTIFY_SOCKET");
  if (socket == nullptr || *socket == '\0') return {};
  TimeNs interval_ns = 0;
  std::string note;
  std::uint64_t usec = 0;
  if (const char* text = std::getenv("WATCHDOG_USEC"); text != nullptr) {
    if (parseDecimal(text, usec) && usec > 0 && usec < static_cast<std::uint64_t>(INT64_MAX / 1000)) {
      interval_ns = static_cast<TimeNs>(usec) * 1000;
    } else {
      note =
          std::string("WATCHDOG_USEC '") + text + "' is not a positive number of microseconds: no watchdog";
    }
  }
  // systemd names the process the watchdog is for; a child that inherited
  // the environment must not feed its parent's watchdog.
  std::uint64_t pid = 0;
  if (const char* text = std::getenv("WATCHDOG_PID"); text != nullptr && interval_ns > 0) {
    if (!parseDecimal(text, pid) || pid != static_cast<std::uint64_t>(::getpid())) interval_ns = 0;
  }
  ServiceNotifier n(socket, interval_ns);
  if (n.message_.empty()) n.message_ = std::move(note);
  return n;
}

ServiceNotifier::ServiceNotifier(std::string_view socket, TimeNs watchdog_interval_ns) {
  // An absolute path, or '@' for Linux's abstract namespace (the name then
  // starts with a NUL and has no terminator).
  const bool abstract = !socket.empty() && socket.front() == '@';
  if (socket.empty() || (!abstract && socket.front() != '/')) {
    message_ = "NOTIFY_SOCKET '" + std::string(socket) + "' is neither an absolute path nor '@' abstract";
    return;
  }
  if (socket.size() + (abstract ? 0 : 1) > sizeof(address_.sun_path)) {
    message_ = "NOTIFY_SOCKET '" + std::string(socket) + "' is longer than a socket address";
    return;
  }
  address_.sun_family = AF_UNIX;
  std::memcpy(address_.sun_path, socket.data(), socket.size());
  if (abstract) address_.sun_path[0] = '\0';
  address_length_ =
      static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + socket.size() + (abstract ? 0 : 1));
  fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd_ < 0) {
    message_ = std::string("socket(AF_UNIX): ") + std::strerror(errno);
    return;
  }
  watchdog_interval_ns_ = watchdog_interval_ns > 0 ? watchdog_interval_ns : 0;
}

ServiceNotifier::~ServiceNotifier() {
  close();
}

ServiceNotifier::ServiceNotifier(ServiceNotifier&& other) noexcept {
  *this = std::move(other);
}

ServiceNotifier& ServiceNotifier::operator=(ServiceNotifier&& other) noexcept {
  if (this == &other) return *this;
  close();
  fd_ = std::exchange(other.fd_, -1);
  address_ = other.address_;
  address_length_ = other.address_length_;
  watchdog_interval_ns_ = other.watchdog_interval_ns_;
  last_feed_ns_ = other.last_feed_ns_;
  fed_ = other.fed_;
  watchdogs_sent_.store(other.watchdogs_sent_.load());
  send_failures_.store(other.send_failures_.load());
  message_ = std::move(other.message_);
  return *this;
}

void ServiceNotifier::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

bool ServiceNotifier::send(std::string_view message) {
  if (fd_ < 0) return false;
  // The address every time rather than connect(): systemd re-executing
  // itself binds a new socket at the same path, which a connected socket
  // would not follow.
  const ssize_t n = ::sendto(fd_, message.data(), message.size(), MSG_DONTWAIT | MSG_NOSIGNAL,
                             reinterpret_cast<const sockaddr*>(&address_), address_length_);
  if (n == static_cast<ssize_t>(message.size())) return true;
  send_failures_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void ServiceNotifier::feedWatchdog(TimeNs now_ns) {
  if (watchdog_interval_ns_ <= 0 || fd_ < 0) return;
  // Half the interval, as sd_watchdog_enabled(3) advises: one late cycle
  // or one lost datagram does not make systemd kill a healthy firmware.
  if (fed_ && now_ns - last_feed_ns_ < watchdog_interval_ns_ / 2) return;
  if (!send("WATCHDOG=1")) return;  // not sent: the next cycle tries again
  fed_ = true;
  last_feed_ns_ = now_ns;
  watchdogs_sent_.fetch_add(1, std::memory_order_relaxed);
}

}  // namespace vigil::rtos
