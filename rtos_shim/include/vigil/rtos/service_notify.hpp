#pragma once
// Telling the service manager how the firmware is (systemd's notify
// protocol, sd_notify(3)): READY=1 once every task runs, WATCHDOG=1 from the
// safety task, STOPPING=1 when an orderly stop begins. vigil.service is
// Type=notify with WatchdogSec: if the safety task stops running (deadlock,
// crash, a task hogging its CPU), the feed stops and systemd kills and
// restarts the service.
//
// The protocol is one AF_UNIX datagram per message to the socket named by
// $NOTIFY_SOCKET (an absolute path, or '@' for the abstract namespace). This
// is the protocol itself rather than libsystemd's sd_notify(), because on the
// safety path sd_notify() (libsystemd 252, measured) makes ten system calls
// per message (socket, buffer-size get/set, credential lookups, close) and
// sends blocking: with the receiver's queue full it hung the sender. Here the
// socket is opened once, non-blocking; a feed is one clock read and, at most
// every half watchdog interval, one sendto() with MSG_DONTWAIT. No heap, no
// lock, never blocks; a datagram that cannot go now is dropped and the next
// period tries again.
//
// Without $NOTIFY_SOCKET (not started by systemd, the tests) every call is a
// no-op. WATCHDOG=1 is sent only when $WATCHDOG_USEC is set (WatchdogSec in
// the unit) and $WATCHDOG_PID, if set, is this process.
#include <sys/socket.h>
#include <sys/un.h>

#include <atomic>
#include <cstdint>
#include <string>
#include <string_view>

#include "vigil/rtos/clock.hpp"

namespace vigil::rtos {

class ServiceNotifier {
 public:
  // Disabled: every call is a no-op.
  ServiceNotifier() = default;
  // From $NOTIFY_SOCKET, $WATCHDOG_USEC and $WATCHDOG_PID. A malformed value
  // leaves it disabled with the reason in message().
  static ServiceNotifier fromEnvironment();
  // The socket and watchdog interval given (tests); interval 0: no watchdog.
  ServiceNotifier(std::string_view socket, TimeNs watchdog_interval_ns);

  ~ServiceNotifier();
  ServiceNotifier(ServiceNotifier&& other) noexcept;
  ServiceNotifier& operator=(ServiceNotifier&& other) noexcept;
  ServiceNotifier(const ServiceNotifier&) = delete;
  ServiceNotifier& operator=(const ServiceNotifier&) = delete;

  bool enabled() const { return fd_ >= 0; }
  bool watchdogEnabled() const { return enabled() && watchdog_interval_ns_ > 0; }
  TimeNs watchdogIntervalNs() const { return watchdog_interval_ns_; }
  // Why it is disabled when $NOTIFY_SOCKET was set but unusable; else empty.
  const std::string& message() const { return message_; }

  // READY=1: start-up is over, the tasks run (main thread).
  bool ready() { return send("READY=1"); }
  // STOPPING=1: the orderly stop has begun (main thread).
  bool stopping() { return send("STOPPING=1"); }
  // WATCHDOG=1 if half the interval has passed since the last one went out
  // (CLOCK_MONOTONIC, as systemd's own watchdog clock). Real-time safe: call
  // it from the safety task's every cycle, from one thread only.
  void feedWatchdog() { feedWatchdog(MonotonicClock().now()); }
  void feedWatchdog(TimeNs now_ns);

  // Watchdog datagrams sent, and those that could not go (queue full, no
  // receiver); any thread may read them.
  std::uint64_t watchdogsSent() const { return watchdogs_sent_.load(std::memory_order_relaxed); }
  std::uint64_t sendFailures() const { return send_failures_.load(std::memory_order_relaxed); }

 private:
  bool send(std::string_view message);
  void close();

  int fd_ = -1;
  sockaddr_un address_{};
  socklen_t address_length_ = 0;
  TimeNs watchdog_interval_ns_ = 0;
  TimeNs last_feed_ns_ = 0;
  bool fed_ = false;
  std::atomic<std::uint64_t> watchdogs_sent_{0};
  std::atomic<std::uint64_t> send_failures_{0};
  std::string message_;
};

}  // namespace vigil::rtos
