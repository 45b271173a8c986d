// SCAFFOLD: replaced by the real command in this change.
#include "vigil/app/cli.hpp"

namespace vigil::app {

Command addDemoCommand(CLI::App& app) {
  auto* sub = app.add_subcommand("demo", "(not yet built)");
  return {sub, [] { return badInput("demo", "not built yet"); }};
}

}  // namespace vigil::app
