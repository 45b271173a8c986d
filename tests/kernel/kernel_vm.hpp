#pragma once
// Shared by the kernel tests (tests/kernel/test_kernel_*.cpp): what decides
// skip against fail, and the simulated far ends the guest offers
// (docs/kernel-tests.md; ../shared/docs/kernel-test-vm.md "The guest").
//
// On the host (no CAN, GPIO or uinput in its kernel) a test skips and names
// the interface; inside the VM (run-in-vm sets VIGIL_KERNEL_VM=1) the same
// absence is a failure, so a harness gap can never pass as a skip.
#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace vigil::kernel_test {

inline bool inKernelVm() {
  const char* v = std::getenv("VIGIL_KERNEL_VM");
  return v != nullptr && std::strcmp(v, "1") == 0;
}

inline std::string errnoText(int err) {
  return std::string(std::strerror(err)) + " (errno " + std::to_string(err) + ")";
}

// Writes `text` to a sysfs/configfs attribute; "" on success, else why not.
inline std::string writeAttribute(const std::string& path, const std::string& text) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) return "open " + path + ": " + errnoText(errno);
  const ssize_t n = ::write(fd, text.data(), text.size());
  const int err = errno;
  ::close(fd);
  if (n != static_cast<ssize_t>(text.size()))
    return "write '" + text + "' to " + path + ": " + errnoText(err);
  return {};
}

// The attribute's content without the trailing newline; "" when unreadable.
inline std::string readAttribute(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return {};
  char buffer[256];
  const ssize_t n = ::read(fd, buffer, sizeof buffer);
  ::close(fd);
  if (n <= 0) return {};
  std::string text(buffer, static_cast<std::size_t>(n));
  while (!text.empty() && (text.back() == '\n' || text.back() == '\0')) text.pop_back();
  return text;
}

// A gpio-sim chip with one bank, created through configfs and removed on
// destruction. The simulated outside world: pull() drives an input line
// (edges included), value() reads what the program drives on an output.
class GpioSimChip {
 public:
  static constexpr const char* kConfigRoot = "/sys/kernel/config/gpio-sim";

  // `name` is the configfs folder (unique per live chip), `label` the
  // chip's label as GPIO_GET_CHIPINFO reports it, `line_names` optional
  // (empty, or one per line). Returns nullptr and sets `error` on failure.
  static std::unique_ptr<GpioSimChip> create(const std::string& name, const std::string& label,
                                             unsigned lines, std::string& error,
                                             const std::vector<std::string>& line_names = {}) {
    namespace fs = std::filesystem;
    std::unique_ptr<GpioSimChip> chip(new GpioSimChip());
    chip->dir_ = std::string(kConfigRoot) + "/" + name;
    chip->lines_ = lines;
    std::error_code ec;
    if (!fs::create_directory(chip->dir_, ec)) {
      error = "mkdir " + chip->dir_ + ": " + (ec ? ec.message() : "exists");
      chip->dir_.clear();
      return nullptr;
    }
    const std::string bank = chip->dir_ + "/bank0";
    if (!fs::create_directory(bank, ec)) {
      error = "mkdir " + bank + ": " + ec.message();
      return nullptr;
    }
    chip->made_bank_ = true;
    if (error = writeAttribute(bank + "/num_lines", std::to_string(lines)); !error.empty()) return nullptr;
    if (error = writeAttribute(bank + "/label", label); !error.empty()) return nullptr;
    for (unsigned i = 0; i < line_names.size() && i < lines; ++i) {
      const std::string line = bank + "/line" + std::to_string(i);
      if (!fs::create_directory(line, ec)) {
        error = "mkdir " + line + ": " + ec.message();
        return nullptr;
      }
      chip->made_lines_.push_back(line);
      if (error = writeAttribute(line + "/name", line_names[i]); !error.empty()) return nullptr;
    }
    if (error = writeAttribute(chip->dir_ + "/live", "1"); !error.empty()) return nullptr;
    chip->live_ = true;
    chip->dev_name_ = readAttribute(chip->dir_ + "/dev_name");
    chip->chip_name_ = readAttribute(bank + "/chip_name");
    if (chip->dev_name_.empty() || chip->chip_name_.empty()) {
      error = "gpio-sim chip " + name + " is live but names no device (dev_name/chip_name empty)";
      return nullptr;
    }
    return chip;
  }

  ~GpioSimChip() {
    if (dir_.empty()) return;
    if (live_) (void)writeAttribute(dir_ + "/live", "0");
    for (const auto& line : made_lines_) ::rmdir(line.c_str());
    if (made_bank_) ::rmdir((dir_ + "/bank0").c_str());
    ::rmdir(dir_.c_str());
  }
  GpioSimChip(const GpioSimChip&) = delete;
  GpioSimChip& operator=(const GpioSimChip&) = delete;

  const std::string& chipName() const { return chip_name_; }  // gpiochipN
  std::string devPath() const { return "/dev/" + chip_name_; }
  unsigned lines() const { return lines_; }

  // sysfs folder of one simulated line: .../sim_gpioN/{pull,value}.
  std::string linePath(unsigned line) const {
    return "/sys/devices/platform/" + dev_name_ + "/" + chip_name_ + "/sim_gpio" + std::to_string(line);
  }
  // Pull an input line up or down (what a button does); "" or why not.
  std::string pull(unsigned line, bool up) const {
    return writeAttribute(linePath(line) + "/pull", up ? "pull-up" : "pull-down");
  }
  // The level the program drives (or the pull, on an input): 0, 1, -1 unreadable.
  int value(unsigned line) const {
    const std::string v = readAttribute(linePath(line) + "/value");
    if (v == "0") return 0;
    if (v == "1") return 1;
    return -1;
  }

 private:
  GpioSimChip() = default;
  std::string dir_;
  std::string dev_name_;
  std::string chip_name_;
  std::vector<std::string> made_lines_;
  unsigned lines_ = 0;
  bool made_bank_ = false;
  bool live_ = false;
};

}  // namespace vigil::kernel_test

// Skip on the host, fail inside the kernel test VM. `what` names the
// interface ("SocketCAN", "/dev/uinput", ...). Use at the top of a TEST.
#define VIGIL_REQUIRE_KERNEL(available, what)                                                 \
  do {                                                                                        \
    if (!(available)) {                                                                       \
      if (::vigil::kernel_test::inKernelVm()) {                                               \
        FAIL() << what << ": missing inside the kernel test VM";                              \
      } else {                                                                                \
        GTEST_SKIP() << what << " not in this kernel; run in the VM: tests/kernel/run-in-vm " \
                     << "build/release/tests/kernel/<binary>";                                \
      }                                                                                       \
    }                                                                                         \
  } while (0)
