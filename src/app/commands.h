#pragma once

#include <functional>

#include <CLI/CLI.hpp>

#include "handeye/core/error.h"

namespace handeye::app {

/// Exit codes of the `handeye` tool.
enum ExitCode : int {
  kExitFull = 0,        ///< full calibration (or a command that succeeded)
  kExitInternal = 1,    ///< a bug or an unexpected failure
  kExitBadInput = 2,    ///< bad input: files, options; nothing was written
  kExitPartial = 3,     ///< partial calibration: the output says what is observable
};

/// The exit code of a failure of this kind: kExitBadInput for what the user can fix in the
/// files, options or directories given (bad input, bad option, I/O, a kinematic description),
/// kExitInternal for the rest (a missing vision module, the bus, an image that cannot be
/// decoded: none of them comes from a command's arguments).
ExitCode ExitCodeOf(ErrorKind kind);

/// Makes `run` the callback of `command`: its return value goes to *exit_code. A
/// std::invalid_argument escaping `run` (an options struct's Validate() refusing a value the
/// user gave) is rethrown as Error(ErrorKind::kBadOption); every Error reaches RunHandeye,
/// which reports it and maps its kind to the exit code.
void SetCommandRun(CLI::App* command, int* exit_code, std::function<int()> run);

/// Registers `handeye calibrate`; when it runs, *exit_code receives its status.
void AddCalibrateCommand(CLI::App& app, int* exit_code);

/// Registers `handeye generate` (synthetic pose files and truth);
/// when it runs, *exit_code receives its status.
void AddGenerateCommand(CLI::App& app, int* exit_code);

/// Registers `handeye synth` (the synthetic robot world as an LCM log);
/// when it runs, *exit_code receives its status.
void AddSynthCommand(CLI::App& app, int* exit_code);

/// Registers `handeye monitor` (prints what handeyed publishes);
/// when it runs, *exit_code receives its status.
void AddMonitorCommand(CLI::App& app, int* exit_code);

/// The whole `handeye` command line: parses, dispatches, maps exceptions to exit codes.
int RunHandeye(int argc, char** argv);

}  // namespace handeye::app
