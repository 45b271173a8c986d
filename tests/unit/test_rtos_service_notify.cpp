// The notify protocol to systemd (rtos::ServiceNotifier): what a fake
// service manager receives, the watchdog's rate limit, the environment it
// is configured from, and that the safety task's feed neither allocates nor
// blocks (the receiver's queue full, as systemd busy elsewhere leaves it).
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <string>

#include "allocation_counter.hpp"
#include "fake_service_manager.hpp"
#include "test_data.hpp"
#include "vigil/rtos/clock.hpp"
#include "vigil/rtos/service_notify.hpp"

namespace {

using vigil::rtos::kNsPerMs;
using vigil::rtos::MonotonicClock;
using vigil::rtos::ServiceNotifier;
using vigil::test::FakeServiceManager;

TEST(ServiceNotifier, ReadyWatchdogStoppingReachTheServiceManager) {
  FakeServiceManager manager;
  ServiceNotifier n(manager.address(), 1000 * kNsPerMs);
  ASSERT_TRUE(n.enabled()) << n.message();
  ASSERT_TRUE(n.watchdogEnabled());
  EXPECT_TRUE(n.ready());
  EXPECT_EQ(manager.receive(1000), "READY=1");
  n.feedWatchdog();
  EXPECT_EQ(manager.receive(1000), "WATCHDOG=1");
  EXPECT_TRUE(n.stopping());
  EXPECT_EQ(manager.receive(1000), "STOPPING=1");
  EXPECT_EQ(manager.receive(50), std::nullopt);
  EXPECT_EQ(n.watchdogsSent(), 1u);
  EXPECT_EQ(n.sendFailures(), 0u);
}

TEST(ServiceNotifier, SocketFileAsSystemdMakesIt) {
  const auto dir = vigil::test::scratchDir("notify_socket_file");
  FakeServiceManager manager((dir / "notify").string());
  ServiceNotifier n(manager.address(), 0);
  ASSERT_TRUE(n.enabled()) << n.message();
  EXPECT_FALSE(n.watchdogEnabled()) << "no WatchdogSec: no WATCHDOG=1";
  EXPECT_TRUE(n.ready());
  EXPECT_EQ(manager.receive(1000), "READY=1");
  n.feedWatchdog();
  EXPECT_EQ(manager.receive(50), std::nullopt);
}

TEST(ServiceNotifier, WatchdogAtMostEveryHalfInterval) {
  FakeServiceManager manager;
  ServiceNotifier n(manager.address(), 100 * kNsPerMs);
  // The safety task at 50 Hz for 300 ms (explicit times: no waiting).
  int received = 0;
  for (std::int64_t t = 0; t <= 300 * kNsPerMs; t += 20 * kNsPerMs) {
    n.feedWatchdog(1'000 * kNsPerMs + t);
    while (manager.receive(0)) ++received;
  }
  // Sent at 0, 60, 120, 180, 240, 300 ms: the first cycle at or after 50 ms.
  EXPECT_EQ(received, 6);
  EXPECT_EQ(n.watchdogsSent(), 6u);
}

TEST(ServiceNotifier, DisabledIsANoOp) {
  ServiceNotifier n;
  EXPECT_FALSE(n.enabled());
  EXPECT_FALSE(n.ready());
  n.feedWatchdog();
  EXPECT_FALSE(n.stopping());
  EXPECT_EQ(n.sendFailures(), 0u);
}

TEST(ServiceNotifier, FromTheEnvironment) {
  FakeServiceManager manager;
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
  EXPECT_FALSE(ServiceNotifier::fromEnvironment().enabled()) << "not under systemd";

  ::setenv("NOTIFY_SOCKET", manager.address().c_str(), 1);
  {
    auto n = ServiceNotifier::fromEnvironment();
    EXPECT_TRUE(n.enabled());
    EXPECT_FALSE(n.watchdogEnabled()) << "no WATCHDOG_USEC";
  }
  ::setenv("WATCHDOG_USEC", "3000000", 1);
  {
    auto n = ServiceNotifier::fromEnvironment();
    EXPECT_TRUE(n.watchdogEnabled());
    EXPECT_EQ(n.watchdogIntervalNs(), 3000 * kNsPerMs);
  }
  ::setenv("WATCHDOG_PID", std::to_string(::getpid()).c_str(), 1);
  EXPECT_TRUE(ServiceNotifier::fromEnvironment().watchdogEnabled()) << "this process's watchdog";
  ::setenv("WATCHDOG_PID", std::to_string(::getpid() + 1).c_str(), 1);
  EXPECT_FALSE(ServiceNotifier::fromEnvironment().watchdogEnabled()) << "another process's watchdog";
  ::unsetenv("WATCHDOG_PID");
  ::setenv("WATCHDOG_USEC", "3s", 1);
  {
    auto n = ServiceNotifier::fromEnvironment();
    EXPECT_TRUE(n.enabled());
    EXPECT_FALSE(n.watchdogEnabled());
    EXPECT_NE(n.message().find("WATCHDOG_USEC '3s'"), std::string::npos) << n.message();
  }
  ::setenv("NOTIFY_SOCKET", "relative/socket", 1);
  {
    auto n = ServiceNotifier::fromEnvironment();
    EXPECT_FALSE(n.enabled());
    EXPECT_NE(n.message().find("neither an absolute path"), std::string::npos) << n.message();
  }
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("WATCHDOG_USEC");
}

TEST(ServiceNotifier, FeedNeitherAllocatesNorBlocksWithTheQueueFull) {
  FakeServiceManager manager;  // never reads: its queue fills up
  ServiceNotifier n(manager.address(), 2 * kNsPerMs);
  const MonotonicClock clock;
  const auto t0 = clock.now();
  std::uint64_t allocations = 0;
  {
    const vigil::test::AllocationScope scope;
    for (std::int64_t i = 0; i < 2000; ++i) n.feedWatchdog(i * kNsPerMs);
    allocations = scope.count();
  }
  const auto elapsed_ms = (clock.now() - t0) / kNsPerMs;
  EXPECT_EQ(allocations, 0u);
  EXPECT_GT(n.watchdogsSent(), 0u);
  EXPECT_GT(n.sendFailures(), 0u) << "the queue filled (net.unix.max_dgram_qlen) and sends were dropped";
  EXPECT_LT(elapsed_ms, 10000) << "2000 feeds took " << elapsed_ms << " ms: the feed blocked";
  // Once the manager reads again, the next feed goes out.
  while (manager.receive(0)) {
  }
  const auto sent = n.watchdogsSent();
  n.feedWatchdog(10'000 * kNsPerMs);
  EXPECT_EQ(n.watchdogsSent(), sent + 1);
  EXPECT_EQ(manager.receive(1000), "WATCHDOG=1");
}

}  // namespace
