#pragma once

namespace handeye::app {

/// The whole `handeye-bench` command line (the accuracy and timing benchmark, or the renderer
/// timing with --render): parses, runs, maps exceptions to the exit codes of commands.h.
int RunHandeyeBench(int argc, char** argv);

}  // namespace handeye::app
