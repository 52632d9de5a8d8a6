#include <exception>
#include <iostream>
#include <string>

#include "commands.h"
#include "vision_module.h"

#ifndef HANDEYE_VERSION
#define HANDEYE_VERSION "unknown"
#endif

namespace handeye::app {

int RunHandeye(int argc, char** argv) {
  CLI::App app{"handeye: hand-eye calibration from robot and camera poses (AX = XB)"};
  app.set_version_flag("--version", std::string("handeye ") + HANDEYE_VERSION);
  app.require_subcommand(1);
  int exit_code = kExitFull;
  AddCalibrateCommand(app, &exit_code);
  AddGenerateCommand(app, &exit_code);
  AddSynthCommand(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitFull : kExitBadInput;
  } catch (const VisionModuleError& e) {
    std::cerr << "handeye: " << e.what() << "\n";
    return kExitInternal;
  } catch (const std::exception& e) {
    std::cerr << "handeye: internal error: " << e.what() << "\n";
    return kExitInternal;
  }
  return exit_code;
}

}  // namespace handeye::app
