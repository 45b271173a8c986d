// The libgpiod backend's configuration: role-to-line validation and the
// errors it gives when a chip is missing (this machine has no GPIO chip; the
// lines themselves are tested against gpio-sim in tests/kernel).
#include <gtest/gtest.h>

#include "vigil/drivers/hw/gpiod_backend.hpp"

namespace hw = vigil::drivers::hw;
using vigil::drivers::ButtonPress;
using vigil::drivers::GpioButton;
using vigil::drivers::GpioOutput;

namespace {
hw::GpiodConfig wiredConfig() {
  hw::GpiodConfig config;
  config.buttons[0] = {"gpiochip0", 0, true, hw::GpioBias::kPullUp};
  config.buttons[1] = {"gpiochip0", 1, true, hw::GpioBias::kPullUp};
  config.buttons[2] = {"gpiochip0", 2, true, hw::GpioBias::kPullUp};
  config.outputs[0] = {"gpiochip0", 4, false, hw::GpioBias::kAsIs};
  config.outputs[1] = {"gpiochip0", 5, false, hw::GpioBias::kAsIs};
  config.outputs[2] = {"gpiochip1", 4, true, hw::GpioBias::kAsIs};  // same offset, other chip: fine
  return config;
}
}  // namespace

TEST(GpiodConfig, AWellFormedMapIsValid) {
  EXPECT_TRUE(wiredConfig().validate());
  EXPECT_TRUE(hw::GpiodConfig{}.validate());  // nothing wired
}

TEST(GpiodConfig, TwoRolesOnOneLineAreRefused) {
  auto config = wiredConfig();
  config.outputs[2] = {"gpiochip0", 1, false, hw::GpioBias::kAsIs};
  const auto valid = config.validate();
  ASSERT_FALSE(valid);
  EXPECT_NE(valid.error().message.find("siren"), std::string::npos) << valid.error().message;
  EXPECT_NE(valid.error().message.find("patrol"), std::string::npos) << valid.error().message;
}

TEST(GpiodConfig, BadRoles) {
  auto config = wiredConfig();
  config.outputs[0].bias = hw::GpioBias::kPullUp;
  EXPECT_NE(config.validate().error().message.find("inputs only"), std::string::npos);
  config = wiredConfig();
  config.buttons[1].chip.clear();
  EXPECT_NE(config.validate().error().message.find("no chip"), std::string::npos);
  config = wiredConfig();
  config.buttons[1].offset = -2;
  EXPECT_FALSE(config.validate());
  config = wiredConfig();
  config.debounce_ns = -1;
  EXPECT_FALSE(config.validate());
}

TEST(GpiodBackend, MissingChipNamesTheRoleAndChip) {
  hw::GpiodConfig config;
  config.outputs[2] = {"vigil-no-such-chip", 3, false, hw::GpioBias::kAsIs};
  hw::GpiodBackend backend(config);
  const auto configured = backend.configure();
  ASSERT_FALSE(configured);
  EXPECT_NE(configured.error().message.find("siren (vigil-no-such-chip:3)"), std::string::npos)
      << configured.error().message;
  EXPECT_EQ(backend.state(), vigil::drivers::LifecycleState::kUnconfigured);
}

TEST(GpiodBackend, UnwiredRolesAndTheLifecycle) {
  hw::GpiodBackend backend(hw::GpiodConfig{});
  ASSERT_TRUE(backend.configure());
  backend.set(GpioOutput::kSiren, true, 0);  // INACTIVE: refused, stays off
  EXPECT_FALSE(backend.get(GpioOutput::kSiren));
  EXPECT_EQ(backend.health().set_rejected, 1U);
  ASSERT_TRUE(backend.activate());
  backend.set(GpioOutput::kSiren, true, 0);
  EXPECT_TRUE(backend.get(GpioOutput::kSiren));
  ASSERT_TRUE(backend.deactivate());
  EXPECT_FALSE(backend.get(GpioOutput::kSiren));  // off at deactivate
  ButtonPress press;
  EXPECT_FALSE(backend.nextPress(press));
  EXPECT_TRUE(backend.health().ok());
}
