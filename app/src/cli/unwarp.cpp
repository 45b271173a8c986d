// SCAFFOLD: replaced by the real command in this change.
#include "vigil/app/cli.hpp"

namespace vigil::app {

Command addUnwarpCommand(CLI::App& app) {
  auto* sub = app.add_subcommand("unwarp", "(not yet built)");
  return {sub, [] { return badInput("unwarp", "not built yet"); }};
}

}  // namespace vigil::app
