// SCAFFOLD: replaced by the real command in this change.
#include "vigil/app/cli.hpp"

namespace vigil::app {

Command addIccCommand(CLI::App& app) {
  auto* sub = app.add_subcommand("icc", "(not yet built)");
  return {sub, [] { return badInput("icc", "not built yet"); }};
}

}  // namespace vigil::app
