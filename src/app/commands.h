#pragma once

#include <CLI/CLI.hpp>

namespace handeye::app {

/// Exit codes of the `handeye` tool.
enum ExitCode : int {
  kExitFull = 0,        ///< full calibration (or a command that succeeded)
  kExitInternal = 1,    ///< a bug or an unexpected failure
  kExitBadInput = 2,    ///< bad input: files, options; nothing was written
  kExitPartial = 3,     ///< partial calibration: the output says what is observable
};

/// Registers `handeye calibrate`; when it runs, *exit_code receives its status.
void AddCalibrateCommand(CLI::App& app, int* exit_code);

/// Registers `handeye generate` (synthetic pose files and truth);
/// when it runs, *exit_code receives its status.
void AddGenerateCommand(CLI::App& app, int* exit_code);

/// Registers `handeye synth` (the synthetic robot world as an LCM log);
/// when it runs, *exit_code receives its status.
void AddSynthCommand(CLI::App& app, int* exit_code);

/// The whole `handeye` command line: parses, dispatches, maps exceptions to exit codes.
int RunHandeye(int argc, char** argv);

}  // namespace handeye::app
