// vigil: the firmware and its tools, one binary with subcommands.
#include <iostream>
#include <vector>

#include <CLI/CLI.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "vigil/app/cli.hpp"

int main(int argc, char** argv) {
  // The log goes to stderr (journald keeps it on a robot); the tools print
  // their results on stdout and log only warnings. `vigil run` logs more.
  spdlog::set_default_logger(spdlog::stderr_color_mt("vigil"));
  spdlog::set_level(spdlog::level::warn);
  CLI::App app{"Vigil: patrol-robot firmware (panoramic teach-and-repeat, anomaly alarms)", "vigil"};
  app.set_version_flag("--version", std::string("vigil ") + VIGIL_VERSION);
  app.require_subcommand(1);

  const std::vector<vigil::app::Command> commands{
      vigil::app::addCalibrateMirrorCommand(app),
      vigil::app::addUnwarpCommand(app),
      vigil::app::addIccCommand(app),
      vigil::app::addStereoCommand(app),
      vigil::app::addDetectCommand(app),
      vigil::app::addEvalCommand(app),
      vigil::app::addDemoCommand(app),
      vigil::app::addSimCommand(app),
      vigil::app::addSimEvalCommand(app),
      vigil::app::addAnomalyEvalCommand(app),
      vigil::app::addConfigCommand(app),
      vigil::app::addRunCommand(app),
      vigil::app::addDoctorCommand(app),
  };

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // One line naming the problem; exit 2 as for any bad input.
    std::cerr << "vigil: " << e.what() << "\n";
    return vigil::app::kExitBadInput;
  }
  for (const auto& command : commands) {
    if (command.parser->parsed()) {
      try {
        return command.action();
      } catch (const std::exception& e) {
        std::cerr << "vigil " << command.parser->get_name() << ": " << e.what() << "\n";
        return vigil::app::kExitFailure;
      }
    }
  }
  return vigil::app::kExitBadInput;
}
