#pragma once

namespace handeye::daemon {

/// Exit statuses of handeyed.
constexpr int kExitOk = 0;
constexpr int kExitInternal = 1;  ///< an unexpected failure (a bug, the bus failing mid-run)
constexpr int kExitBadInput = 2;  ///< the command line, the configuration or a file they name is unusable

/// `handeyed --config FILE [--lcm-url URL] [--state-dir DIR] [--replay LOG] [--record OUT]`
/// and `handeyed --version`: parses the arguments, loads the configuration (every problem at
/// once), builds the bus (LCM on the URL, or the log replayed on its own clock), runs the daemon
/// until SIGTERM/SIGINT or the end of the replay, saves its state, and maps failures to the
/// exit statuses above.
int RunHandeyed(int argc, char** argv);

}  // namespace handeye::daemon
