// SCAFFOLD: replaced by the real command in this change.
#include "vigil/app/cli.hpp"

namespace vigil::app {

Command addCalibrateMirrorCommand(CLI::App& app) {
  auto* sub = app.add_subcommand("calibrate-mirror", "(not yet built)");
  return {sub, [] { return badInput("calibrate-mirror", "not built yet"); }};
}

}  // namespace vigil::app
