// vigil doctor: is every device the robot file names there and usable now?
//
//   vigil doctor [--config F]   F: /etc/vigil/robot.toml by default
//
// One line per check on stdout, "OK   <check>: <what>" or "FAIL <check>:
// <cause> — <fix>" (app/doctor.hpp, docs/doctor.md), then a count. Exit 0
// when every check passed, 1 when one failed, 2 for a configuration `vigil
// config check` or `vigil run` refuses (one line on stderr, as everywhere).
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>

#include "vigil/app/cli.hpp"
#include "vigil/app/doctor.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/app/runtime.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "doctor";

struct DoctorCliOptions {
  std::string config = "/etc/vigil/robot.toml";
};

int doctorCli(const DoctorCliOptions& opt) {
  auto config = loadRobotConfig(opt.config);
  if (!config) return badInput(kName, config.error().message);
  if (const std::string why = runMismatch(*config); !why.empty())
    return badInput(kName, config->source.string() + ": " + why);
  // A V4L2 camera that opens but sends nothing blocks the capture thread in
  // select() for OpenCV's timeout (10 s by default), and closing the camera
  // waits for it: 2 s keeps the camera check near its own timeout. Read by
  // OpenCV at the first capture, so set before any camera opens; a value
  // the user set wins.
  ::setenv("OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT", "2", /*overwrite=*/0);
  std::cout << formatCheck({"config",
                            true,
                            opt.config + " (" + config->name + ": camera " + config->camera.backend +
                                ", base " + config->base.backend + ", joystick " + config->joystick.backend +
                                ", gpio " + config->gpio.backend + ")",
                            {}})
            << std::endl;
  // Run from a shell, this process lacks what vigil.service gives the
  // firmware (ambient capabilities, limits): real time is judged with the
  // installed unit's grants. Started by systemd (INVOCATION_ID set), the
  // process has its unit's grants or not, and is judged alone.
  const ServiceGrants service =
      std::getenv("INVOCATION_ID") == nullptr ? readServiceGrants(serviceUnitFiles()) : ServiceGrants{};
  int failed = 0;
  const auto checks = runDoctor(
      *config, {},
      [&](const DoctorCheck& c) {
        if (!c.ok) ++failed;
        std::cout << formatCheck(c) << std::endl;  // flushed: the next check may take its timeout
      },
      service);
  std::cout << "vigil doctor: " << checks.size() + 1 << " checks, "
            << (failed == 0 ? std::string("all passed") : std::to_string(failed) + " failed") << "\n";
  return failed == 0 ? kExitOk : kExitFailure;
}

}  // namespace

Command addDoctorCommand(CLI::App& app) {
  auto opt = std::make_shared<DoctorCliOptions>();
  auto* sub = app.add_subcommand(
      kName, "Check every configured device: one line per check, OK or the cause and the fix");
  sub->add_option("--config", opt->config, "Robot configuration (TOML)")->capture_default_str();
  return {sub, [opt] { return doctorCli(*opt); }};
}

}  // namespace vigil::app
