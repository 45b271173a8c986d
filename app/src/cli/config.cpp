// vigil config: the robot configuration file without running anything.
//
//   vigil config check [F] validate F (every key, every file it names); exit 0 or
//                          one line naming file, line and key, exit 2
//   vigil config dump [F]  print the effective configuration (defaults filled in)
// F defaults to the robot's own file, /etc/vigil/robot.toml.
#include <iostream>
#include <memory>
#include <string>

#include "vigil/app/cli.hpp"
#include "vigil/app/robot_config.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "config";

constexpr const char* kRobotFile = "/etc/vigil/robot.toml";

struct ConfigCliOptions {
  std::string check_file = kRobotFile;
  std::string dump_file = kRobotFile;
};

}  // namespace

Command addConfigCommand(CLI::App& app) {
  auto opt = std::make_shared<ConfigCliOptions>();
  auto* sub = app.add_subcommand(kName, "Validate or print a robot configuration file");
  sub->require_subcommand(1);
  auto* check = sub->add_subcommand("check", "Validate a configuration file without running");
  check->add_option("file", opt->check_file, "Robot configuration (TOML)")->capture_default_str();
  auto* dump = sub->add_subcommand("dump", "Print the effective configuration, defaults filled in");
  dump->add_option("file", opt->dump_file, "Robot configuration (TOML)")->capture_default_str();
  return {sub, [opt, check] {
            const bool checking = check->parsed();
            auto config = loadRobotConfig(checking ? opt->check_file : opt->dump_file);
            if (!config) return badInput(kName, config.error().message);
            if (checking)
              std::cout << opt->check_file << ": OK (" << config->name << ", camera "
                        << config->camera.backend << ", base " << config->base.backend << ", control "
                        << config->firmware.tasks.control_hz << " Hz)\n";
            else
              std::cout << formatRobotConfig(*config);
            return kExitOk;
          }};
}

}  // namespace vigil::app
