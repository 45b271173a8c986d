// The libgpiod backend against gpio-sim lines, inside the kernel test VM
// (../shared/docs/kernel-test-vm.md): each test makes its own simulated
// chip through configfs, the backend requests lines on it, and the test
// plays the outside world through sysfs (sim_gpioN/pull drives an input,
// sim_gpioN/value shows an output). Skips with the reason on a host without
// gpio-sim; inside the VM (VIGIL_KERNEL_VM=1) a missing gpio-sim fails.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "vigil/drivers/hw/gpiod_backend.hpp"

namespace hw = vigil::drivers::hw;
using vigil::drivers::ButtonPress;
using vigil::drivers::GpioButton;
using vigil::drivers::GpioOutput;

namespace {

constexpr const char* kConfigfs = "/sys/kernel/config/gpio-sim";

bool writeFile(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  out.flush();
  return static_cast<bool>(out);
}

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  std::string s = text.str();
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

void sleepMs(int ms) {
  std::this_thread::sleep_for(std::chrono::milliseconds(ms));
}

// One gpio-sim chip with 8 lines, made live for the test and removed after.
class SimChip {
 public:
  explicit SimChip(const std::string& name) : dir_(std::string(kConfigfs) + "/" + name) {
    if (::mkdir(dir_.c_str(), 0755) != 0 || ::mkdir((dir_ + "/bank0").c_str(), 0755) != 0) {
      error_ = "mkdir " + dir_ + "/bank0: " + std::strerror(errno);
      return;
    }
    label_ = name;
    if (!writeFile(dir_ + "/bank0/num_lines", "8") || !writeFile(dir_ + "/bank0/label", label_) ||
        !writeFile(dir_ + "/live", "1")) {
      error_ = "configure " + dir_ + ": " + std::strerror(errno);
      return;
    }
    dev_name_ = readFile(dir_ + "/dev_name");
    chip_name_ = readFile(dir_ + "/bank0/chip_name");
    if (dev_name_.empty() || chip_name_.empty()) error_ = "no dev_name/chip_name under " + dir_;
  }
  ~SimChip() {
    writeFile(dir_ + "/live", "0");
    ::rmdir((dir_ + "/bank0").c_str());
    ::rmdir(dir_.c_str());
  }
  const std::string& error() const { return error_; }
  const std::string& chipName() const { return chip_name_; }  // "gpiochipN"
  const std::string& label() const { return label_; }
  std::string line(int offset, const char* attribute) const {
    return "/sys/devices/platform/" + dev_name_ + "/" + chip_name_ + "/sim_gpio" + std::to_string(offset) +
           "/" + attribute;
  }
  // The outside world: pull the line up or down (an input's level).
  bool pull(int offset, bool up) const {
    return writeFile(line(offset, "pull"), up ? "pull-up" : "pull-down");
  }
  // What the program drives on an output (the physical level).
  std::string value(int offset) const { return readFile(line(offset, "value")); }

 private:
  std::string dir_;
  std::string label_;
  std::string dev_name_;
  std::string chip_name_;
  std::string error_;
};

std::string whyNoGpioSim() {
  struct stat info {};
  if (::stat(kConfigfs, &info) != 0) {
    return std::string(kConfigfs) + ": " + std::strerror(errno) +
           " (no gpio-sim / configfs in this kernel) — run in the kernel test VM";
  }
  return {};
}

#define REQUIRE_GPIO_SIM()                                          \
  do {                                                              \
    const std::string why = whyNoGpioSim();                         \
    if (!why.empty()) {                                             \
      if (std::getenv("VIGIL_KERNEL_VM") != nullptr) FAIL() << why; \
      GTEST_SKIP() << why;                                          \
    }                                                               \
  } while (false)

std::string uniqueName(const char* what) {
  return std::string("vigil-") + what + "-" + std::to_string(::getpid());
}

// Buttons on offsets 0..2 wired active-low (pressed = pulled to ground,
// the usual wiring with a pull-up), lamps on 4 and 5, siren on 6.
hw::GpiodConfig robotWiring(const std::string& chip) {
  hw::GpiodConfig config;
  for (int i = 0; i < 3; ++i)
    config.buttons[static_cast<std::size_t>(i)] = {chip, i, true, hw::GpioBias::kPullUp};
  config.outputs[0] = {chip, 4, false, hw::GpioBias::kAsIs};  // alarm lamp, active-high
  config.outputs[1] = {chip, 5, true, hw::GpioBias::kAsIs};   // fault lamp, active-low
  config.outputs[2] = {chip, 6, false, hw::GpioBias::kAsIs};  // siren, active-high
  return config;
}

std::vector<ButtonPress> pressesWithin(hw::GpiodBackend& backend, int ms) {
  std::vector<ButtonPress> presses;
  for (int t = 0; t < ms; t += 2) {
    ButtonPress press;
    while (backend.nextPress(press)) presses.push_back(press);
    sleepMs(2);
  }
  return presses;
}

}  // namespace

TEST(KernelGpio, ButtonPressIsOneDebouncedPress) {
  REQUIRE_GPIO_SIM();
  SimChip chip(uniqueName("buttons"));
  ASSERT_TRUE(chip.error().empty()) << chip.error();
  hw::GpiodBackend backend(robotWiring(chip.chipName()));
  const auto configured = backend.configure();
  ASSERT_TRUE(configured) << configured.error().message;
  ASSERT_TRUE(backend.activate());
  // The requested pull-up holds the idle button high.
  EXPECT_EQ(chip.value(1), "1");
  EXPECT_TRUE(pressesWithin(backend, 50).empty());

  ASSERT_TRUE(chip.pull(1, false));  // patrol pressed: line to ground
  auto presses = pressesWithin(backend, 60);
  ASSERT_EQ(presses.size(), 1U);
  EXPECT_EQ(presses[0].button, GpioButton::kPatrol);
  EXPECT_GT(presses[0].stamp_ns, 0);
  ASSERT_TRUE(chip.pull(1, true));  // released: no press
  EXPECT_TRUE(pressesWithin(backend, 60).empty());
  EXPECT_GE(backend.health().edges, 2U);  // + maybe one from the pull-up at request
  EXPECT_TRUE(backend.health().ok());
}

TEST(KernelGpio, BouncingContactGivesOnePress) {
  REQUIRE_GPIO_SIM();
  SimChip chip(uniqueName("bounce"));
  ASSERT_TRUE(chip.error().empty()) << chip.error();
  hw::GpiodBackend backend(robotWiring(chip.chipName()));
  ASSERT_TRUE(backend.configure());
  ASSERT_TRUE(backend.activate());
  // Five edges 2 ms apart (all inside the 30 ms debounce), ending pressed.
  for (bool up : {false, true, false, true, false}) {
    ASSERT_TRUE(chip.pull(0, up));
    sleepMs(2);
  }
  auto presses = pressesWithin(backend, 80);
  ASSERT_EQ(presses.size(), 1U);
  EXPECT_EQ(presses[0].button, GpioButton::kTeach);
  // The v1 uAPI reads the level in its irq thread, so quick edges may
  // arrive merged: at least one more edge than the press, discarded.
  EXPECT_GE(backend.health().edges, 2U);
  EXPECT_GE(backend.health().bounces, 1U);
  std::printf("[ measured ] 5 contact edges: %u edge events, %u discarded as bounce, 1 press\n",
              backend.health().edges, backend.health().bounces);
  // Released, then pressed again after the debounce: a second press.
  ASSERT_TRUE(chip.pull(0, true));
  sleepMs(50);
  ASSERT_TRUE(chip.pull(0, false));
  presses = pressesWithin(backend, 60);
  EXPECT_EQ(presses.size(), 1U);
}

TEST(KernelGpio, SirenAndLampsAreDrivenAndSafeByDefault) {
  REQUIRE_GPIO_SIM();
  SimChip chip(uniqueName("outputs"));
  ASSERT_TRUE(chip.error().empty()) << chip.error();
  {
    // By label this time (gpiod_chip_open_lookup takes name, path, label).
    hw::GpiodBackend backend(robotWiring(chip.label()));
    const auto configured = backend.configure();
    ASSERT_TRUE(configured) << configured.error().message;
    // Requested off: siren low, the active-low fault lamp high.
    EXPECT_EQ(chip.value(6), "0");
    EXPECT_EQ(chip.value(5), "1");
    EXPECT_EQ(chip.value(4), "0");
    backend.set(GpioOutput::kSiren, true, 0);  // INACTIVE: refused
    EXPECT_EQ(chip.value(6), "0");
    ASSERT_TRUE(backend.activate());
    backend.set(GpioOutput::kSiren, true, 0);
    backend.set(GpioOutput::kFaultLamp, true, 0);
    EXPECT_EQ(chip.value(6), "1");
    EXPECT_EQ(chip.value(5), "0");  // active-low: lit = low
    EXPECT_TRUE(backend.get(GpioOutput::kSiren));
    ASSERT_TRUE(backend.deactivate());
    EXPECT_EQ(chip.value(6), "0");
    EXPECT_EQ(chip.value(5), "1");
    ASSERT_TRUE(backend.activate());
    backend.set(GpioOutput::kSiren, true, 0);
    EXPECT_EQ(chip.value(6), "1");
  }
  // Destroyed: driven off, then released.
  EXPECT_EQ(chip.value(6), "0");
}

TEST(KernelGpio, CrashOfTheOwnerReleasesTheSirenAndARestartStartsOff) {
  REQUIRE_GPIO_SIM();
  SimChip chip(uniqueName("crash"));
  ASSERT_TRUE(chip.error().empty()) << chip.error();
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // The owner: siren on, then it dies without any cleanup.
    hw::GpiodBackend backend(robotWiring(chip.chipName()));
    if (!backend.configure() || !backend.activate()) ::_exit(2);
    backend.set(GpioOutput::kSiren, true, 0);
    const char byte = 1;
    if (::write(ready[1], &byte, 1) != 1) ::_exit(3);
    for (;;) ::pause();
  }
  char byte = 0;
  ASSERT_EQ(::read(ready[0], &byte, 1), 1);
  EXPECT_EQ(chip.value(6), "1");
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  ::close(ready[0]);
  ::close(ready[1]);
  // The kernel released the dead process's lines; gpio-sim returns a
  // released line to its pull (pull-down by default). Real controllers may
  // keep the last level instead: see docs/drivers-linux.md.
  EXPECT_EQ(chip.value(6), "0");
  // The restart requests the lines again (not busy) with the siren off.
  hw::GpiodBackend restarted(robotWiring(chip.chipName()));
  const auto configured = restarted.configure();
  ASSERT_TRUE(configured) << configured.error().message;
  EXPECT_EQ(chip.value(6), "0");
}

TEST(KernelGpio, LineOutOfRangeIsAClearError) {
  REQUIRE_GPIO_SIM();
  SimChip chip(uniqueName("range"));
  ASSERT_TRUE(chip.error().empty()) << chip.error();
  hw::GpiodConfig config;
  config.outputs[2] = {chip.chipName(), 42, false, hw::GpioBias::kAsIs};
  hw::GpiodBackend backend(config);
  const auto configured = backend.configure();
  ASSERT_FALSE(configured);
  EXPECT_NE(configured.error().message.find("siren (" + chip.chipName() + ":42)"), std::string::npos)
      << configured.error().message;
}
