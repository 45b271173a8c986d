#pragma once
// A stand-in for systemd's end of the notify protocol (sd_notify(3)): an
// AF_UNIX datagram socket whose address goes into $NOTIFY_SOCKET (or into a
// ServiceNotifier directly), and what arrived on it.
//
// receive() is for tests that read in their own thread. Drain() reads on a
// thread of its own and counts without touching the heap, for tests whose
// allocation counter is armed process-wide while the firmware runs.
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstddef>
#include <cstring>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>

namespace vigil::test {

class FakeServiceManager {
 public:
  // An abstract-namespace name, unique per process and instance: nothing to
  // clean up in the file system, no length trouble with deep build paths.
  FakeServiceManager() {
    static std::atomic<int> instance{0};
    address_ = "@vigil-test-" + std::to_string(::getpid()) + "-" + std::to_string(instance++);
    bindTo(address_);
  }
  // A socket file at `path` (the form systemd itself uses).
  explicit FakeServiceManager(const std::string& path) : address_(path) {
    ::unlink(path.c_str());
    bindTo(path);
  }
  ~FakeServiceManager() {
    stopDrain();
    if (fd_ >= 0) ::close(fd_);
    if (!address_.empty() && address_.front() == '/') ::unlink(address_.c_str());
  }
  FakeServiceManager(const FakeServiceManager&) = delete;
  FakeServiceManager& operator=(const FakeServiceManager&) = delete;

  // What $NOTIFY_SOCKET is set to.
  const std::string& address() const { return address_; }

  // The next datagram, or nullopt after timeout_ms without one.
  std::optional<std::string> receive(int timeout_ms) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) <= 0) return std::nullopt;
    std::array<char, 4096> buffer{};
    const ssize_t n = ::recv(fd_, buffer.data(), buffer.size(), 0);
    if (n < 0) return std::nullopt;
    return std::string(buffer.data(), static_cast<std::size_t>(n));
  }

  // Counts per message kind, and the arrival index (from 1) of the first
  // READY=1 and the last STOPPING=1; filled by drain().
  struct Counts {
    std::atomic<int> messages{0};
    std::atomic<int> ready{0};
    std::atomic<int> watchdog{0};
    std::atomic<int> stopping{0};
    std::atomic<int> other{0};
    std::atomic<int> first_ready_at{0};
    std::atomic<int> stopping_at{0};
  };
  const Counts& counts() const { return counts_; }

  // Reads and counts every datagram on a thread of its own until
  // stopDrain(); allocates nothing after it started.
  void drain() {
    draining_.store(true);
    drainer_ = std::thread([this] {
      std::array<char, 256> buffer{};
      while (draining_.load()) {
        pollfd p{fd_, POLLIN, 0};
        if (::poll(&p, 1, 20) <= 0) continue;
        const ssize_t n = ::recv(fd_, buffer.data(), buffer.size(), 0);
        if (n <= 0) continue;
        const std::string_view m(buffer.data(), static_cast<std::size_t>(n));
        const int at = ++counts_.messages;
        if (m == "READY=1") {
          if (counts_.ready++ == 0) counts_.first_ready_at = at;
        } else if (m == "WATCHDOG=1") {
          ++counts_.watchdog;
        } else if (m == "STOPPING=1") {
          ++counts_.stopping;
          counts_.stopping_at = at;
        } else {
          ++counts_.other;
        }
      }
    });
  }
  void stopDrain() {
    if (!drainer_.joinable()) return;
    // What was sent before the stop is still read: one last pass.
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    draining_.store(false);
    drainer_.join();
  }

 private:
  void bindTo(const std::string& name) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (fd_ < 0) throw std::runtime_error("socket(AF_UNIX) failed");
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    if (name.size() >= sizeof(a.sun_path)) throw std::runtime_error("socket name too long: " + name);
    std::memcpy(a.sun_path, name.data(), name.size());
    const bool abstract = name.front() == '@';
    if (abstract) a.sun_path[0] = '\0';
    const auto length =
        static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + name.size() + (abstract ? 0 : 1));
    if (::bind(fd_, reinterpret_cast<const sockaddr*>(&a), length) != 0)
      throw std::runtime_error("bind " + name + ": " + std::strerror(errno));
  }

  int fd_ = -1;
  std::string address_;
  Counts counts_;
  std::atomic<bool> draining_{false};
  std::thread drainer_;
};

}  // namespace vigil::test
