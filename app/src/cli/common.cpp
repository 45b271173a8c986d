#include <iostream>

#include "vigil/app/cli.hpp"

namespace vigil::app {

int badInput(const std::string& command, const std::string& message) {
  std::cerr << "vigil " << command << ": " << message << "\n";
  return kExitBadInput;
}

}  // namespace vigil::app
