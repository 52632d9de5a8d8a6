#include <exception>
#include <iostream>
#include <stdexcept>
#include <string>
#include <utility>

#include "commands.h"

#ifndef HANDEYE_VERSION
#define HANDEYE_VERSION "unknown"
#endif

namespace handeye::app {
namespace {

// "handeye calibrate" when that subcommand was parsed, else "handeye": who speaks on stderr.
std::string Speaker(const CLI::App& app) {
  std::string name = "handeye";
  for (const CLI::App* command : app.get_subcommands()) name += " " + command->get_name();
  return name;
}

}  // namespace

ExitCode ExitCodeOf(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::kBadInput:
    case ErrorKind::kBadOption:
    case ErrorKind::kIo:
    case ErrorKind::kKinematics:
      return kExitBadInput;
    case ErrorKind::kBus:
    case ErrorKind::kImageDecode:
    case ErrorKind::kMissingModule:
      return kExitInternal;
  }
  return kExitInternal;
}

void SetCommandRun(CLI::App* command, int* exit_code, std::function<int()> run) {
  command->callback([exit_code, run = std::move(run)]() {
    try {
      *exit_code = run();
    } catch (const std::invalid_argument& e) {
      throw Error(ErrorKind::kBadOption, e.what());
    }
  });
}

int RunHandeye(int argc, char** argv) {
  CLI::App app{"handeye: hand-eye calibration from robot and camera poses (AX = XB)"};
  app.set_version_flag("--version", std::string("handeye ") + HANDEYE_VERSION);
  app.require_subcommand(1);
  int exit_code = kExitFull;
  AddCalibrateCommand(app, &exit_code);
  AddGenerateCommand(app, &exit_code);
  AddSynthCommand(app, &exit_code);
  AddMonitorCommand(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitFull : kExitBadInput;
  } catch (const Error& e) {
    // Bad input lists one problem (file:line: reason) per line.
    std::cerr << Speaker(app) << ": " << (e.kind() == ErrorKind::kBadInput ? "bad input:\n" : "")
              << e.what() << "\n";
    return ExitCodeOf(e.kind());
  } catch (const std::exception& e) {
    std::cerr << "handeye: internal error: " << e.what() << "\n";
    return kExitInternal;
  }
  return exit_code;
}

}  // namespace handeye::app
