// The AgileX CAN driver against the simulated base on a real SocketCAN bus
// (vcan0), inside the kernel test VM (../shared/docs/kernel-test-vm.md).
// On a host without CAN or without vcan0 every test skips and says why;
// inside the VM (VIGIL_KERNEL_VM=1) a missing bus is a failure.
#include <gtest/gtest.h>
#include <linux/can/error.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fcntl.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vigil/drivers/hw/agilex_can_base.hpp"
#include "vigil/drivers/hw/can_socket.hpp"
#include "vigil/rtos/clock.hpp"

namespace hw = vigil::drivers::hw;
using vigil::drivers::BaseCommand;
using vigil::drivers::BaseFailure;
using vigil::drivers::BaseOdometry;
using vigil::drivers::HealthLevel;

namespace {

constexpr const char* kBus = "vcan0";
constexpr std::int64_t kMs = 1'000'000;

// Empty when vcan0 can be used, else why not.
std::string whyNoBus() {
  const int fd = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (fd < 0) {
    return std::string("socket(PF_CAN): ") + std::strerror(errno) + " — run in the kernel test VM";
  }
  ifreq request{};
  std::strncpy(request.ifr_name, kBus, IFNAMSIZ - 1);
  const bool found = ::ioctl(fd, SIOCGIFINDEX, &request) == 0;
  const int error = errno;
  ::close(fd);
  if (!found)
    return std::string("SIOCGIFINDEX ") + kBus + ": " + std::strerror(error) + " — run in the kernel test VM";
  return {};
}

#define REQUIRE_VCAN()                                              \
  do {                                                              \
    const std::string why = whyNoBus();                             \
    if (!why.empty()) {                                             \
      if (std::getenv("VIGIL_KERNEL_VM") != nullptr) FAIL() << why; \
      GTEST_SKIP() << why;                                          \
    }                                                               \
  } while (false)

// Brings the interface up or down (SIOCSIFFLAGS; the VM runs us as root).
bool setLink(bool up) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  if (fd < 0) return false;
  ifreq request{};
  std::strncpy(request.ifr_name, kBus, IFNAMSIZ - 1);
  bool ok = ::ioctl(fd, SIOCGIFFLAGS, &request) == 0;
  if (ok) {
    if (up) {
      request.ifr_flags = static_cast<short>(request.ifr_flags | IFF_UP);
    } else {
      request.ifr_flags = static_cast<short>(request.ifr_flags & ~IFF_UP);
    }
    ok = ::ioctl(fd, SIOCSIFFLAGS, &request) == 0;
  }
  ::close(fd);
  return ok;
}

// The driver, the simulated base and the io loop that services both every
// 2 ms on the monotonic clock, as the firmware's io task would.
hw::SimAgilexParams simParams() {
  hw::SimAgilexParams params;
  params.interface = kBus;
  params.track_width_m = hw::AgilexCanConfig{}.track_width_m;
  return params;
}

hw::AgilexCanConfig driverConfig() {
  hw::AgilexCanConfig config;
  config.interface = kBus;
  return config;
}

struct Bench {
  vigil::rtos::MonotonicClock clock;
  hw::AgilexCanConfig config = driverConfig();
  hw::SimAgilexBase base{simParams()};
  std::unique_ptr<hw::AgilexCanBase> driver = std::make_unique<hw::AgilexCanBase>(config, clock);
  BaseCommand wish{};
  bool commanding = false;

  // Runs the loop for `duration` or until `until` holds; the time it took.
  std::int64_t run(std::int64_t duration, const std::function<bool()>& until = {}) {
    const std::int64_t start = clock.now();
    while (clock.now() - start < duration) {
      const std::int64_t now = clock.now();
      if (commanding) {
        BaseCommand command = wish;
        command.stamp_ns = now;
        (void)driver->send(command);
      }
      base.service(now);
      driver->service(now);
      if (until && until()) break;
      clock.sleepUntil(now + 2 * kMs);
    }
    return clock.now() - start;
  }

  void startDriving() {
    ASSERT_TRUE(base.open());
    const auto configured = driver->configure();
    ASSERT_TRUE(configured) << configured.error().message;
    ASSERT_TRUE(driver->activate());
    run(1000 * kMs, [&] { return driver->status().can_mode; });
    ASSERT_TRUE(driver->status().can_mode) << "no 0x211 in CAN mode within 1 s";
  }
};

}  // namespace

TEST(KernelCan, EnableDriveAndOdometryMatchesTheBase) {
  REQUIRE_VCAN();
  Bench bench;
  bench.startDriving();
  EXPECT_EQ(bench.base.mode(), hw::agilex::ControlMode::kCan);
  bench.wish = {0, 0.3, 0.2};
  bench.commanding = true;
  const std::uint32_t before = bench.base.commandsReceived();
  const std::int64_t took = bench.run(2000 * kMs);
  const double commands_per_s = (bench.base.commandsReceived() - before) / (static_cast<double>(took) * 1e-9);
  // 50 Hz, never more; a late io loop (emulated CPU on a loaded host) skips
  // a slot rather than bursting, so a little less is possible.
  EXPECT_LE(commands_per_s, 51.0);
  EXPECT_GE(commands_per_s, 42.0);
  BaseOdometry odometry;
  ASSERT_TRUE(bench.driver->latestOdometry(odometry));
  // The newest 0x311 is up to 20 ms older than the base's truth now.
  EXPECT_NEAR(odometry.x_m, bench.base.trueX(), 0.015);
  EXPECT_NEAR(odometry.y_m, bench.base.trueY(), 0.015);
  EXPECT_NEAR(odometry.heading_rad, bench.base.trueHeading(), 0.01);
  EXPECT_GT(odometry.distance_m, 0.5);
  EXPECT_NEAR(odometry.linear_mps, 0.3, 1e-9);
  EXPECT_TRUE(odometry.motors_enabled);
  EXPECT_EQ(bench.driver->health().level, HealthLevel::kOk);
  std::printf("[ measured ] %.1f commands/s; odometry x %.4f y %.4f th %.4f vs base %.4f %.4f %.4f\n",
              commands_per_s, odometry.x_m, odometry.y_m, odometry.heading_rad, bench.base.trueX(),
              bench.base.trueY(), bench.base.trueHeading());
  ASSERT_TRUE(bench.driver->deactivate());
  bench.run(600 * kMs);
  EXPECT_EQ(bench.base.appliedLinearMps(), 0.0);
}

TEST(KernelCan, SilentBaseIsALinkTimeoutAndRecovers) {
  REQUIRE_VCAN();
  Bench bench;
  bench.startDriving();
  bench.wish = {0, 0.2, 0.0};
  bench.commanding = true;
  bench.run(200 * kMs);
  bench.base.setSilent(true);
  const std::int64_t detected = bench.run(2000 * kMs, [&] { return bench.driver->status().link_timeout; });
  ASSERT_TRUE(bench.driver->status().link_timeout);
  EXPECT_LE(detected, bench.config.link_timeout_ns + 50 * kMs);
  EXPECT_EQ(bench.driver->health().level, HealthLevel::kFailed);
  EXPECT_EQ(bench.driver->health().count(BaseFailure::kLinkTimeout), 1U);
  std::printf("[ measured ] link timeout reported %.0f ms after the base fell silent (timeout %.0f ms)\n",
              static_cast<double>(detected) * 1e-6, static_cast<double>(bench.config.link_timeout_ns) * 1e-6);
  bench.base.setSilent(false);
  const std::int64_t recovered = bench.run(1000 * kMs, [&] { return !bench.driver->status().link_timeout; });
  EXPECT_FALSE(bench.driver->status().link_timeout);
  EXPECT_LE(recovered, 150 * kMs);
  bench.run(100 * kMs);
  EXPECT_EQ(bench.driver->health().level, HealthLevel::kOk);
  EXPECT_NEAR(bench.base.appliedLinearMps(), 0.2, 1e-9);
}

TEST(KernelCan, EstopBitIsSurfaced) {
  REQUIRE_VCAN();
  Bench bench;
  bench.startDriving();
  bench.wish = {0, 0.2, 0.0};
  bench.commanding = true;
  bench.run(100 * kMs);
  bench.base.setEstop(true);
  BaseOdometry odometry;
  bench.run(500 * kMs, [&] { return bench.driver->latestOdometry(odometry) && odometry.estop; });
  EXPECT_TRUE(odometry.estop);
  EXPECT_FALSE(odometry.motors_enabled);
  EXPECT_EQ(bench.driver->health().count(BaseFailure::kEstop), 1U);
  EXPECT_EQ(bench.driver->health().level, HealthLevel::kDegraded);
  EXPECT_EQ(bench.base.appliedLinearMps(), 0.0);
}

TEST(KernelCan, InjectedBusOffStopsCommandingAndRecovers) {
  REQUIRE_VCAN();
  Bench bench;
  bench.startDriving();
  bench.wish = {0, 0.2, 0.0};
  bench.commanding = true;
  bench.run(100 * kMs);
  // The base falls silent (as it would on a dead bus), then a bus-off error
  // frame from another socket: vcan delivers it to sockets with an error
  // filter as a real controller's driver would.
  bench.base.setSilent(true);
  bench.run(30 * kMs);
  hw::CanSocket injector;
  ASSERT_TRUE(injector.open("injector", kBus, {}, false));
  can_frame busoff{};
  busoff.can_id = CAN_ERR_FLAG | CAN_ERR_BUSOFF;
  busoff.len = CAN_ERR_DLC;
  ASSERT_EQ(injector.write(busoff), hw::CanSocket::Io::kOk) << std::strerror(injector.lastErrno());
  bench.run(200 * kMs, [&] { return bench.driver->status().bus_off; });
  if (bench.driver->status().error_frames == 0) {
    GTEST_SKIP() << "vcan did not deliver the injected error frame (CAN_ERR_FLAG|CAN_ERR_BUSOFF); the "
                    "bus-off state machine is covered by AgilexProtocol.BusOffStopsCommandingAndRecovers";
  }
  ASSERT_TRUE(bench.driver->status().bus_off);
  EXPECT_EQ(bench.driver->health().level, HealthLevel::kFailed);
  const std::uint32_t commands = bench.base.commandsReceived();
  bench.run(200 * kMs);
  EXPECT_EQ(bench.base.commandsReceived(), commands) << "commanded while bus-off";
  // The controller restarted: commanding again.
  can_frame restarted{};
  restarted.can_id = CAN_ERR_FLAG | CAN_ERR_RESTARTED;
  restarted.len = CAN_ERR_DLC;
  ASSERT_EQ(injector.write(restarted), hw::CanSocket::Io::kOk);
  bench.base.setSilent(false);
  bench.run(200 * kMs);
  EXPECT_FALSE(bench.driver->status().bus_off);
  EXPECT_GT(bench.base.commandsReceived(), commands + 5);
  // Bus-off again, recovered this time by frames arriving again.
  ASSERT_EQ(injector.write(busoff), hw::CanSocket::Io::kOk);
  bench.run(200 * kMs);
  EXPECT_FALSE(bench.driver->status().bus_off);
  EXPECT_EQ(bench.driver->status().bus_off_events, 2U);
  EXPECT_EQ(bench.driver->status().bus_recoveries, 2U);
  EXPECT_EQ(bench.driver->health().level, HealthLevel::kOk);
}

TEST(KernelCan, LinkDownDropsWithoutBlockingAndRecovers) {
  REQUIRE_VCAN();
  Bench bench;
  bench.startDriving();
  bench.wish = {0, 0.2, 0.0};
  bench.commanding = true;
  bench.run(100 * kMs);
  ASSERT_TRUE(setLink(false)) << "SIOCSIFFLAGS " << kBus << ": " << std::strerror(errno);
  std::int64_t worst_service = 0;
  const std::int64_t start = bench.clock.now();
  while (bench.clock.now() - start < 700 * kMs) {
    const std::int64_t t0 = bench.clock.now();
    bench.driver->service(t0);
    worst_service = std::max(worst_service, bench.clock.now() - t0);
    bench.clock.sleepUntil(t0 + 2 * kMs);
  }
  EXPECT_TRUE(bench.driver->status().link_timeout);
  EXPECT_GT(bench.driver->health().count(BaseFailure::kQueueFull), 0U);  // writes dropped, counted
  EXPECT_LT(worst_service, 50 * kMs);  // never waits (emulated CPU: generous margin)
  std::printf("[ measured ] link down: %u commands dropped, worst service() %.3f ms, errno %d (%s)\n",
              bench.driver->health().count(BaseFailure::kQueueFull),
              static_cast<double>(worst_service) * 1e-6, bench.driver->lastErrno(),
              std::strerror(bench.driver->lastErrno()));
  ASSERT_TRUE(setLink(true));
  bench.run(2500 * kMs, [&] { return bench.driver->health().level == HealthLevel::kOk; });
  EXPECT_EQ(bench.driver->health().level, HealthLevel::kOk);
  const std::uint32_t commands = bench.base.commandsReceived();
  bench.run(200 * kMs);
  EXPECT_GT(bench.base.commandsReceived(), commands + 5);
}

// What the kernel does with a flood of writes: a refused write comes back
// at once as ENOBUFS/EAGAIN (never a blocked caller). vcan has no transmit
// queue (tx_queue_len 0: each frame loops back synchronously), so there it
// may never refuse one; the test then says so and asserts only that no
// write blocked — the driver's drop-and-count path is shown by
// AgilexProtocol.FullQueueIsCountedAndDropped (host) and by
// KernelCan.LinkDownDropsWithoutBlockingAndRecovers (ENETDOWN, here).
TEST(KernelCan, FloodNeverBlocks) {
  REQUIRE_VCAN();
  hw::CanSocket flooder;
  ASSERT_TRUE(flooder.open("flooder", kBus, {}, false));
  // Non-blocking by construction (and every call is MSG_DONTWAIT).
  EXPECT_NE(::fcntl(flooder.fd(), F_GETFL) & O_NONBLOCK, 0);
  vigil::rtos::MonotonicClock clock;
  const can_frame frame = hw::agilex::encodeMotion(0x7FF, 0.0, 0.0);
  constexpr int kWrites = 20000;
  std::vector<std::int64_t> took(kWrites);
  std::uint32_t refused = 0;
  for (int i = 0; i < kWrites; ++i) {
    const std::int64_t t0 = clock.now();
    if (flooder.write(frame) != hw::CanSocket::Io::kOk) ++refused;
    took[static_cast<std::size_t>(i)] = clock.now() - t0;
  }
  std::sort(took.begin(), took.end());
  const std::int64_t p999 = took[static_cast<std::size_t>(kWrites * 999 / 1000)];
  std::printf(
      "[ measured ] flood of %d frames on %s: %d refused (errno %d), write p99.9 %.3f ms, max %.3f ms\n",
      kWrites, kBus, static_cast<int>(refused), flooder.lastErrno(), static_cast<double>(p999) * 1e-6,
      static_cast<double>(took.back()) * 1e-6);
  // A blocked write would wait until the queue drained (indefinitely on a
  // dead bus). Under qemu's emulation on a loaded host the vCPU itself is
  // sometimes descheduled (the max), so the bound is on the 99.9th percentile.
  EXPECT_LT(p999, 20 * kMs);
  if (refused == 0) {
    std::printf("[ note ] vcan refused no write: ENOBUFS/EAGAIN cannot be produced on vcan (no tx queue)\n");
  } else {
    EXPECT_TRUE(flooder.lastErrno() == ENOBUFS || flooder.lastErrno() == EAGAIN) << flooder.lastErrno();
  }
}
