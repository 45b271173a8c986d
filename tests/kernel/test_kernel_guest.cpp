// The kernel test VM itself (tests/kernel/run-in-vm): the interfaces the
// driver tests rely on exist and behave, checked through the raw kernel
// APIs so that a harness fault is not mistaken for a driver fault.
//   SocketCAN: vcan0 is up; CAN_RAW frames loop back between two sockets,
//     and a receive filter holds.
//   GPIO: a gpio-sim chip made through configfs; the v2 character-device
//     uAPI sees a simulated pull as edge events and drives an output the
//     simulator reads back.
//   uinput/evdev: a virtual pad appears as /dev/input/eventN and its
//     events arrive there.
// On the host each test skips and says why; inside the VM it must pass.
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <linux/gpio.h>
#include <linux/input.h>
#include <linux/uinput.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "kernel_vm.hpp"

namespace {

using vigil::kernel_test::errnoText;

// Closes a file descriptor at scope exit.
struct Fd {
  int fd = -1;
  explicit Fd(int f) : fd(f) {}
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  operator int() const { return fd; }  // NOLINT(google-explicit-constructor): reads like the int it wraps
};

bool readable(int fd, int timeout_ms) {
  pollfd p{fd, POLLIN, 0};
  return ::poll(&p, 1, timeout_ms) == 1 && (p.revents & POLLIN) != 0;
}

bool socketCanAvailable() {
  const int s = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  if (s < 0) return false;
  ::close(s);
  return true;
}

int openCanRaw(const char* ifname, std::string& error) {
  const int s = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  if (s < 0) {
    error = std::string("socket(PF_CAN, CAN_RAW): ") + errnoText(errno);
    return -1;
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(::if_nametoindex(ifname));
  if (addr.can_ifindex == 0 || ::bind(s, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    error = std::string("bind CAN_RAW to ") + ifname + ": " + errnoText(errno);
    ::close(s);
    return -1;
  }
  return s;
}

TEST(KernelGuest, Vcan0IsUp) {
  VIGIL_REQUIRE_KERNEL(socketCanAvailable(), "SocketCAN (PF_CAN)");
  const unsigned index = ::if_nametoindex("vcan0");
  ASSERT_NE(index, 0U) << "no vcan0 (run-in-vm's /init creates it)";
  const std::string flags = vigil::kernel_test::readAttribute("/sys/class/net/vcan0/flags");
  ASSERT_FALSE(flags.empty());
  EXPECT_NE(std::stoul(flags, nullptr, 16) & IFF_UP, 0U) << "vcan0 flags " << flags;
  EXPECT_EQ(vigil::kernel_test::readAttribute("/sys/class/net/vcan0/type"), "280");  // ARPHRD_CAN
}

TEST(KernelGuest, CanRawFramesLoopBackBetweenSockets) {
  VIGIL_REQUIRE_KERNEL(socketCanAvailable(), "SocketCAN (PF_CAN)");
  std::string error;
  const Fd tx(openCanRaw("vcan0", error));
  ASSERT_GE(tx.fd, 0) << error;
  const Fd rx(openCanRaw("vcan0", error));
  ASSERT_GE(rx.fd, 0) << error;
  // Only 0x211 passes rx's filter: the frame sent first must not arrive.
  const can_filter filter{0x211, CAN_SFF_MASK};
  ASSERT_EQ(::setsockopt(rx, SOL_CAN_RAW, CAN_RAW_FILTER, &filter, sizeof filter), 0) << errnoText(errno);

  can_frame other{};
  other.can_id = 0x311;
  other.len = 1;
  ASSERT_EQ(::write(tx, &other, sizeof other), static_cast<ssize_t>(sizeof other)) << errnoText(errno);
  can_frame frame{};
  frame.can_id = 0x211;
  frame.len = 8;
  for (unsigned i = 0; i < 8; ++i) frame.data[i] = static_cast<__u8>(0xA0 + i);
  ASSERT_EQ(::write(tx, &frame, sizeof frame), static_cast<ssize_t>(sizeof frame)) << errnoText(errno);

  ASSERT_TRUE(readable(rx, 2000)) << "no frame on the second socket";
  can_frame got{};
  ASSERT_EQ(::read(rx, &got, sizeof got), static_cast<ssize_t>(sizeof got));
  EXPECT_EQ(got.can_id, 0x211U);
  EXPECT_EQ(got.len, 8);
  EXPECT_EQ(std::memcmp(got.data, frame.data, 8), 0);
  EXPECT_FALSE(readable(rx, 100)) << "a filtered-out frame arrived";
  // The sender does not see its own frame (CAN_RAW_RECV_OWN_MSGS is off).
  EXPECT_FALSE(readable(tx, 100));
}

bool gpioSimAvailable() {
  struct stat st {};
  return ::stat(vigil::kernel_test::GpioSimChip::kConfigRoot, &st) == 0 && S_ISDIR(st.st_mode);
}

// A v2 line request: `offset` with `flags`; the request's fd, or -1.
int requestLine(int chip_fd, unsigned offset, __u64 flags, std::string& error) {
  gpio_v2_line_request request{};
  request.offsets[0] = offset;
  request.num_lines = 1;
  request.config.flags = flags;
  std::strncpy(request.consumer, "vigil-guest-test", sizeof request.consumer - 1);
  if (::ioctl(chip_fd, GPIO_V2_GET_LINE_IOCTL, &request) != 0) {
    error = "GPIO_V2_GET_LINE_IOCTL line " + std::to_string(offset) + ": " + errnoText(errno);
    return -1;
  }
  return request.fd;
}

TEST(KernelGuest, GpioSimPullIsAnEdgeAndOutputIsSeen) {
  VIGIL_REQUIRE_KERNEL(gpioSimAvailable(), "gpio-sim (configfs /sys/kernel/config/gpio-sim)");
  std::string error;
  const auto sim =
      vigil::kernel_test::GpioSimChip::create("guest-test", "vigil-guest", 4, error, {"button", "siren"});
  ASSERT_NE(sim, nullptr) << error;

  const Fd chip(::open(sim->devPath().c_str(), O_RDWR | O_CLOEXEC));
  ASSERT_GE(chip.fd, 0) << sim->devPath() << ": " << errnoText(errno);
  gpiochip_info info{};
  ASSERT_EQ(::ioctl(chip, GPIO_GET_CHIPINFO_IOCTL, &info), 0) << errnoText(errno);
  EXPECT_STREQ(info.label, "vigil-guest");
  EXPECT_EQ(info.lines, 4U);
  gpio_v2_line_info line_info{};
  line_info.offset = 1;
  ASSERT_EQ(::ioctl(chip, GPIO_V2_GET_LINEINFO_IOCTL, &line_info), 0) << errnoText(errno);
  EXPECT_STREQ(line_info.name, "siren");

  // Input with both edges: the simulated pull-up is a rising edge.
  ASSERT_TRUE(sim->pull(0, false).empty());
  const Fd input(requestLine(
      chip, 0, GPIO_V2_LINE_FLAG_INPUT | GPIO_V2_LINE_FLAG_EDGE_RISING | GPIO_V2_LINE_FLAG_EDGE_FALLING,
      error));
  ASSERT_GE(input.fd, 0) << error;
  for (const bool up : {true, false}) {
    const std::string pulled = sim->pull(0, up);
    ASSERT_TRUE(pulled.empty()) << pulled;
    ASSERT_TRUE(readable(input, 2000)) << "no edge event after pull " << (up ? "up" : "down");
    gpio_v2_line_event event{};
    ASSERT_EQ(::read(input, &event, sizeof event), static_cast<ssize_t>(sizeof event));
    EXPECT_EQ(event.id, up ? GPIO_V2_LINE_EVENT_RISING_EDGE : GPIO_V2_LINE_EVENT_FALLING_EDGE);
    EXPECT_EQ(event.offset, 0U);
    EXPECT_GT(event.timestamp_ns, 0U);
    gpio_v2_line_values values{0, 1};
    ASSERT_EQ(::ioctl(input, GPIO_V2_LINE_GET_VALUES_IOCTL, &values), 0) << errnoText(errno);
    EXPECT_EQ(values.bits & 1U, up ? 1U : 0U);
  }

  // Output: what the program drives is what the simulator reads.
  const Fd output(requestLine(chip, 1, GPIO_V2_LINE_FLAG_OUTPUT, error));
  ASSERT_GE(output.fd, 0) << error;
  for (const unsigned level : {1U, 0U, 1U}) {
    gpio_v2_line_values values{level, 1};
    ASSERT_EQ(::ioctl(output, GPIO_V2_LINE_SET_VALUES_IOCTL, &values), 0) << errnoText(errno);
    EXPECT_EQ(sim->value(1), static_cast<int>(level));
  }
}

bool uinputAvailable() {
  return ::access("/dev/uinput", R_OK | W_OK) == 0;
}

bool setBit(int fd, unsigned long request, int bit) {
  return ::ioctl(fd, request, bit) == 0;
}

bool emit(int fd, __u16 type, __u16 code, __s32 value) {
  input_event event{};
  event.type = type;
  event.code = code;
  event.value = value;
  return ::write(fd, &event, sizeof event) == static_cast<ssize_t>(sizeof event);
}

TEST(KernelGuest, UinputPadAppearsAsEvdevNode) {
  VIGIL_REQUIRE_KERNEL(uinputAvailable(), "/dev/uinput");
  const Fd ui(::open("/dev/uinput", O_WRONLY | O_NONBLOCK | O_CLOEXEC));
  ASSERT_GE(ui.fd, 0) << errnoText(errno);
  ASSERT_TRUE(setBit(ui, UI_SET_EVBIT, EV_KEY) && setBit(ui, UI_SET_EVBIT, EV_ABS) &&
              setBit(ui, UI_SET_KEYBIT, BTN_SOUTH) && setBit(ui, UI_SET_KEYBIT, BTN_EAST) &&
              setBit(ui, UI_SET_ABSBIT, ABS_X) && setBit(ui, UI_SET_ABSBIT, ABS_Y))
      << errnoText(errno);
  for (const __u16 axis : {__u16{ABS_X}, __u16{ABS_Y}}) {
    uinput_abs_setup abs{};
    abs.code = axis;
    abs.absinfo.minimum = -32768;
    abs.absinfo.maximum = 32767;
    abs.absinfo.flat = 128;
    ASSERT_EQ(::ioctl(ui, UI_ABS_SETUP, &abs), 0) << errnoText(errno);
  }
  uinput_setup setup{};
  setup.id.bustype = BUS_VIRTUAL;
  setup.id.vendor = 0x1234;
  setup.id.product = 0x5678;
  std::strncpy(setup.name, "vigil-guest-pad", UINPUT_MAX_NAME_SIZE - 1);
  ASSERT_EQ(::ioctl(ui, UI_DEV_SETUP, &setup), 0) << errnoText(errno);
  ASSERT_EQ(::ioctl(ui, UI_DEV_CREATE), 0) << errnoText(errno);

  char sysname[64] = {};
  ASSERT_GE(::ioctl(ui, UI_GET_SYSNAME(sizeof sysname), sysname), 0) << errnoText(errno);
  // /sys/devices/virtual/input/inputN/eventM names the node devtmpfs makes.
  const std::string sys = std::string("/sys/devices/virtual/input/") + sysname;
  std::string node;
  for (int attempt = 0; attempt < 200 && node.empty(); ++attempt) {
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(sys, ec)) {
      const std::string name = entry.path().filename();
      if (name.rfind("event", 0) == 0 && ::access(("/dev/input/" + name).c_str(), R_OK) == 0)
        node = "/dev/input/" + name;
    }
    if (node.empty()) ::usleep(10'000);
  }
  ASSERT_FALSE(node.empty()) << "no /dev/input/event* for " << sys;

  const Fd ev(::open(node.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC));
  ASSERT_GE(ev.fd, 0) << node << ": " << errnoText(errno);
  char name[64] = {};
  ASSERT_GE(::ioctl(ev, EVIOCGNAME(sizeof name), name), 0) << errnoText(errno);
  EXPECT_STREQ(name, "vigil-guest-pad");
  input_absinfo absinfo{};
  ASSERT_EQ(::ioctl(ev, EVIOCGABS(ABS_X), &absinfo), 0) << errnoText(errno);
  EXPECT_EQ(absinfo.minimum, -32768);
  EXPECT_EQ(absinfo.maximum, 32767);
  EXPECT_EQ(absinfo.flat, 128);

  ASSERT_TRUE(emit(ui, EV_ABS, ABS_X, -20000) && emit(ui, EV_KEY, BTN_SOUTH, 1) &&
              emit(ui, EV_SYN, SYN_REPORT, 0))
      << errnoText(errno);
  std::vector<input_event> events;
  while (events.empty() || events.back().type != EV_SYN) {
    ASSERT_TRUE(readable(ev, 2000)) << "no events on " << node << " after " << events.size();
    input_event event{};
    ASSERT_EQ(::read(ev, &event, sizeof event), static_cast<ssize_t>(sizeof event));
    events.push_back(event);
  }
  ASSERT_EQ(events.size(), 3U);
  EXPECT_EQ(events[0].type, EV_ABS);
  EXPECT_EQ(events[0].code, ABS_X);
  EXPECT_EQ(events[0].value, -20000);
  EXPECT_EQ(events[1].type, EV_KEY);
  EXPECT_EQ(events[1].code, BTN_SOUTH);
  EXPECT_EQ(events[1].value, 1);
  EXPECT_EQ(events[2].code, SYN_REPORT);

  EXPECT_EQ(::ioctl(ui, UI_DEV_DESTROY), 0) << errnoText(errno);
}

TEST(KernelGuest, HostSkipsAndGuestSaysSo) {
  // The environment run-in-vm promises: VIGIL_KERNEL_VM=1 is what turns a
  // missing interface from a skip into a failure.
  if (!vigil::kernel_test::inKernelVm()) GTEST_SKIP() << "not inside the kernel test VM";
  EXPECT_TRUE(socketCanAvailable());
  EXPECT_TRUE(gpioSimAvailable());
  EXPECT_TRUE(uinputAvailable());
}

}  // namespace
