#pragma once
// The `vigil` command line: one binary, subcommands (docs/architecture.md).
// Each subcommand lives in app/src/cli/<name>.cpp and registers itself here.
// Exit codes: 0 success, 2 bad input (one line on stderr naming the problem),
// 1 any other failure.
#include <functional>
#include <string>

#include <CLI/CLI.hpp>

namespace vigil::app {

constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;
constexpr int kExitBadInput = 2;

// A subcommand: its CLI11 node and the action run when it was selected
// (returns the exit code).
struct Command {
  CLI::App* parser = nullptr;
  std::function<int()> action;
};

// Registration functions: add the subcommand and its options to `app`.
Command addCalibrateMirrorCommand(CLI::App& app);
Command addUnwarpCommand(CLI::App& app);
Command addIccCommand(CLI::App& app);
Command addStereoCommand(CLI::App& app);
Command addDetectCommand(CLI::App& app);
Command addEvalCommand(CLI::App& app);
Command addDemoCommand(CLI::App& app);
Command addSimCommand(CLI::App& app);
Command addSimEvalCommand(CLI::App& app);
Command addAnomalyEvalCommand(CLI::App& app);
Command addConfigCommand(CLI::App& app);
Command addRunCommand(CLI::App& app);
Command addDoctorCommand(CLI::App& app);

// Prints "vigil <command>: <message>" on stderr and returns kExitBadInput.
int badInput(const std::string& command, const std::string& message);

}  // namespace vigil::app
