// The evdev gamepad driver against a virtual pad made with uinput, inside
// the kernel test VM (../shared/docs/kernel-test-vm.md): the test moves the
// sticks and presses the deadman through /dev/uinput, the driver reads the
// event node the kernel made for it, like a real pad. Skips with the reason
// on a host without uinput; inside the VM (VIGIL_KERNEL_VM=1) that fails.
#include <dirent.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/uinput.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "vigil/drivers/hw/evdev_joystick.hpp"
#include "vigil/drivers/joystick.hpp"
#include "vigil/rtos/clock.hpp"

namespace hw = vigil::drivers::hw;
using vigil::drivers::buttonHeld;
using vigil::drivers::JoystickState;
using vigil::drivers::TeleopMapping;

namespace {

constexpr std::int64_t kMs = 1'000'000;

std::string whyNoUinput() {
  const int fd = ::open("/dev/uinput", O_WRONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return std::string("/dev/uinput: ") + std::strerror(errno) + " — run in the kernel test VM";
  ::close(fd);
  return {};
}

#define REQUIRE_UINPUT()                                            \
  do {                                                              \
    const std::string why = whyNoUinput();                          \
    if (!why.empty()) {                                             \
      if (std::getenv("VIGIL_KERNEL_VM") != nullptr) FAIL() << why; \
      GTEST_SKIP() << why;                                          \
    }                                                               \
  } while (false)

// A virtual gamepad: left stick ABS_X/ABS_Y (-32768..32767, flat 128), a
// trigger ABS_Z (0..255), buttons BTN_SOUTH..BTN_START.
class VirtualPad {
 public:
  explicit VirtualPad(const std::string& name) : name_(name) {
    fd_ = ::open("/dev/uinput", O_WRONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) {
      error_ = std::string("open /dev/uinput: ") + std::strerror(errno);
      return;
    }
    bool ok = ::ioctl(fd_, UI_SET_EVBIT, EV_KEY) == 0 && ::ioctl(fd_, UI_SET_EVBIT, EV_ABS) == 0 &&
              ::ioctl(fd_, UI_SET_EVBIT, EV_SYN) == 0;
    for (int key : {BTN_SOUTH, BTN_EAST, BTN_NORTH, BTN_WEST, BTN_TL, BTN_TR, BTN_SELECT, BTN_START}) {
      ok = ok && ::ioctl(fd_, UI_SET_KEYBIT, key) == 0;
    }
    ok = ok && setupAxis(ABS_X, -32768, 32767, 128) && setupAxis(ABS_Y, -32768, 32767, 128) &&
         setupAxis(ABS_Z, 0, 255, 0);
    uinput_setup setup{};
    setup.id.bustype = BUS_VIRTUAL;
    setup.id.vendor = 0x1209;  // pid.codes test vendor
    setup.id.product = 0x0001;
    std::strncpy(setup.name, name_.c_str(), UINPUT_MAX_NAME_SIZE - 1);
    ok = ok && ::ioctl(fd_, UI_DEV_SETUP, &setup) == 0 && ::ioctl(fd_, UI_DEV_CREATE) == 0;
    if (!ok) {
      error_ = std::string("uinput setup: ") + std::strerror(errno);
      return;
    }
    char sysname[64] = {};
    if (::ioctl(fd_, UI_GET_SYSNAME(sizeof(sysname)), sysname) < 0) {
      error_ = std::string("UI_GET_SYSNAME: ") + std::strerror(errno);
      return;
    }
    // /sys/devices/virtual/input/inputN/eventM → /dev/input/eventM (devtmpfs).
    const std::string dir = std::string("/sys/devices/virtual/input/") + sysname;
    for (int attempt = 0; attempt < 100 && node_.empty(); ++attempt) {
      if (DIR* d = ::opendir(dir.c_str())) {
        while (dirent* entry = ::readdir(d)) {
          if (std::strncmp(entry->d_name, "event", 5) == 0)
            node_ = std::string("/dev/input/") + entry->d_name;
        }
        ::closedir(d);
      }
      struct stat info {};
      if (!node_.empty() && ::stat(node_.c_str(), &info) != 0) node_.clear();
      if (node_.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (node_.empty()) error_ = "no event node under " + dir;
  }
  ~VirtualPad() { destroy(); }
  void destroy() {
    if (fd_ < 0) return;
    ::ioctl(fd_, UI_DEV_DESTROY);
    ::close(fd_);
    fd_ = -1;
  }
  bool emit(std::uint16_t type, std::uint16_t code, std::int32_t value) {
    input_event event{};
    event.type = type;
    event.code = code;
    event.value = value;
    return ::write(fd_, &event, sizeof(event)) == static_cast<ssize_t>(sizeof(event));
  }
  bool report() { return emit(EV_SYN, SYN_REPORT, 0); }
  const std::string& error() const { return error_; }
  const std::string& node() const { return node_; }

 private:
  bool setupAxis(std::uint16_t code, std::int32_t minimum, std::int32_t maximum, std::int32_t flat) {
    uinput_abs_setup axis{};
    axis.code = code;
    axis.absinfo.minimum = minimum;
    axis.absinfo.maximum = maximum;
    axis.absinfo.flat = flat;
    return ::ioctl(fd_, UI_SET_ABSBIT, code) == 0 && ::ioctl(fd_, UI_ABS_SETUP, &axis) == 0;
  }
  std::string name_;
  std::string node_;
  std::string error_;
  int fd_ = -1;
};

std::string padName() {
  return "vigil-test-pad-" + std::to_string(::getpid());
}

// Services the driver every 2 ms until `until` holds or `duration` passes.
bool serviceUntil(hw::EvdevJoystick& pad, vigil::rtos::MonotonicClock& clock, std::int64_t duration,
                  const std::function<bool(const JoystickState&)>& until) {
  const std::int64_t start = clock.now();
  while (clock.now() - start < duration) {
    pad.service(clock.now());
    JoystickState state;
    if (pad.latest(state) && until(state)) return true;
    clock.sleepUntil(clock.now() + 2 * kMs);
  }
  return false;
}

}  // namespace

TEST(KernelGamepad, SticksAndDeadmanWithCorrectSignAndScale) {
  REQUIRE_UINPUT();
  VirtualPad virtual_pad(padName());
  ASSERT_TRUE(virtual_pad.error().empty()) << virtual_pad.error();
  vigil::rtos::MonotonicClock clock;
  hw::EvdevConfig config;
  config.path = virtual_pad.node();
  config.required = true;
  hw::EvdevJoystick pad(config, clock);
  const auto configured = pad.configure();
  ASSERT_TRUE(configured) << configured.error().message;
  ASSERT_TRUE(pad.activate());
  JoystickState state;
  ASSERT_TRUE(pad.latest(state));
  EXPECT_TRUE(state.connected);
  EXPECT_FLOAT_EQ(state.axes[1], 0.0F);
  EXPECT_FLOAT_EQ(state.axes[2], 1.0F);  // trigger released reads +1

  // Stick full up and half left, deadman (BTN_SOUTH) held.
  ASSERT_TRUE(virtual_pad.emit(EV_ABS, ABS_Y, -32768));
  ASSERT_TRUE(virtual_pad.emit(EV_ABS, ABS_X, -16384));
  ASSERT_TRUE(virtual_pad.emit(EV_KEY, BTN_SOUTH, 1));
  ASSERT_TRUE(virtual_pad.report());
  ASSERT_TRUE(serviceUntil(pad, clock, 500 * kMs, [](const JoystickState& s) { return buttonHeld(s, 0); }));
  ASSERT_TRUE(pad.latest(state));
  EXPECT_FLOAT_EQ(state.axes[1], 1.0F);    // up = +
  EXPECT_NEAR(state.axes[0], 0.5F, 1e-3);  // left = +
  const TeleopMapping mapping;
  const auto command = mapping.map(state);
  EXPECT_TRUE(command.enabled);
  EXPECT_NEAR(command.linear_mps, 0.5, 1e-6);  // forward at scale_linear
  EXPECT_GT(command.angular_radps, 0.2);       // left = counter-clockwise = +

  // Deadman released: a zero command.
  ASSERT_TRUE(virtual_pad.emit(EV_KEY, BTN_SOUTH, 0));
  ASSERT_TRUE(virtual_pad.report());
  ASSERT_TRUE(serviceUntil(pad, clock, 500 * kMs, [](const JoystickState& s) { return !buttonHeld(s, 0); }));
  ASSERT_TRUE(pad.latest(state));
  EXPECT_FALSE(mapping.map(state).enabled);
  EXPECT_EQ(mapping.map(state).linear_mps, 0.0);
}

TEST(KernelGamepad, StateAtOpenComesFromTheDevice) {
  REQUIRE_UINPUT();
  VirtualPad virtual_pad(padName());
  ASSERT_TRUE(virtual_pad.error().empty()) << virtual_pad.error();
  // Held before the driver opens the pad: EVIOCGABS / EVIOCGKEY read it.
  ASSERT_TRUE(virtual_pad.emit(EV_ABS, ABS_Y, 32767));
  ASSERT_TRUE(virtual_pad.emit(EV_KEY, BTN_EAST, 1));
  ASSERT_TRUE(virtual_pad.report());
  vigil::rtos::MonotonicClock clock;
  hw::EvdevConfig config;
  config.name = padName();  // found by name this time
  config.required = true;
  hw::EvdevJoystick pad(config, clock);
  const auto configured = pad.configure();
  ASSERT_TRUE(configured) << configured.error().message;
  EXPECT_EQ(std::string(pad.devicePath()), virtual_pad.node());
  ASSERT_TRUE(pad.activate());
  JoystickState state;
  ASSERT_TRUE(pad.latest(state));
  EXPECT_FLOAT_EQ(state.axes[1], -1.0F);  // down = -
  EXPECT_TRUE(buttonHeld(state, 1));
}

TEST(KernelGamepad, OverflowIsResynchronised) {
  REQUIRE_UINPUT();
  VirtualPad virtual_pad(padName());
  ASSERT_TRUE(virtual_pad.error().empty()) << virtual_pad.error();
  vigil::rtos::MonotonicClock clock;
  hw::EvdevConfig config;
  config.path = virtual_pad.node();
  hw::EvdevJoystick pad(config, clock);
  ASSERT_TRUE(pad.configure());
  ASSERT_TRUE(pad.activate());
  // Far more events than evdev's client buffer holds, while the driver
  // does not read: the kernel drops them and queues SYN_DROPPED.
  for (int i = 0; i < 3000; ++i) {
    ASSERT_TRUE(virtual_pad.emit(EV_ABS, ABS_X, (i % 2 == 0) ? -1000 - i : 1000 + i));
    ASSERT_TRUE(virtual_pad.report());
  }
  ASSERT_TRUE(virtual_pad.emit(EV_ABS, ABS_X, -32768));  // the final state: full left
  ASSERT_TRUE(virtual_pad.emit(EV_KEY, BTN_WEST, 1));
  ASSERT_TRUE(virtual_pad.report());
  ASSERT_TRUE(serviceUntil(pad, clock, 500 * kMs, [](const JoystickState& s) { return buttonHeld(s, 3); }));
  JoystickState state;
  ASSERT_TRUE(pad.latest(state));
  EXPECT_FLOAT_EQ(state.axes[0], 1.0F);
  EXPECT_GE(pad.health().dropped_reports, 1U) << "the kernel did not report SYN_DROPPED";
  EXPECT_EQ(pad.health().resync_failures, 0U);
  std::printf("[ measured ] %u SYN_DROPPED, %u events read\n", pad.health().dropped_reports,
              pad.health().events);
}

TEST(KernelGamepad, UnplugIsSeenAtOnceAndTheReturnReconnects) {
  REQUIRE_UINPUT();
  auto virtual_pad = std::make_unique<VirtualPad>(padName());
  ASSERT_TRUE(virtual_pad->error().empty()) << virtual_pad->error();
  vigil::rtos::MonotonicClock clock;
  hw::EvdevConfig config;
  config.name = padName();
  config.reopen_period_ns = 100 * kMs;
  hw::EvdevJoystick pad(config, clock);
  ASSERT_TRUE(pad.configure());
  ASSERT_TRUE(pad.activate());
  ASSERT_TRUE(virtual_pad->emit(EV_ABS, ABS_Y, -32768));
  ASSERT_TRUE(virtual_pad->emit(EV_KEY, BTN_SOUTH, 1));
  ASSERT_TRUE(virtual_pad->report());
  ASSERT_TRUE(serviceUntil(pad, clock, 500 * kMs, [](const JoystickState& s) { return buttonHeld(s, 0); }));
  const TeleopMapping mapping;
  JoystickState state;
  ASSERT_TRUE(pad.latest(state));
  ASSERT_TRUE(mapping.map(state).enabled);

  virtual_pad->destroy();    // unplugged mid-teach
  pad.service(clock.now());  // one service call
  ASSERT_TRUE(pad.latest(state));
  EXPECT_FALSE(state.connected);
  const auto command = mapping.map(state);
  EXPECT_FALSE(command.enabled);
  EXPECT_EQ(command.linear_mps, 0.0);
  EXPECT_EQ(pad.health().disconnects, 1U);

  virtual_pad = std::make_unique<VirtualPad>(padName());  // plugged back in
  ASSERT_TRUE(virtual_pad->error().empty()) << virtual_pad->error();
  ASSERT_TRUE(serviceUntil(pad, clock, 1000 * kMs, [](const JoystickState& s) { return s.connected; }));
  EXPECT_EQ(pad.health().reconnects, 1U);
  ASSERT_TRUE(virtual_pad->emit(EV_ABS, ABS_Y, 32767));
  ASSERT_TRUE(virtual_pad->report());
  ASSERT_TRUE(serviceUntil(pad, clock, 500 * kMs, [](const JoystickState& s) { return s.axes[1] < -0.99F; }));
}
