#pragma once

#include <cstdint>
#include <string>

namespace handeye::daemon {

/// The sd_notify(3) protocol without libsystemd: datagrams such as "READY=1", "STATUS=...",
/// "WATCHDOG=1" to the AF_UNIX socket named by $NOTIFY_SOCKET (a path, or '@' for the abstract
/// namespace). Without the variable (not started by systemd) every call does nothing.
class SystemdNotifier {
 public:
  /// Reads NOTIFY_SOCKET and WATCHDOG_USEC (and WATCHDOG_PID, which must be ours when set).
  SystemdNotifier();
  ~SystemdNotifier();
  SystemdNotifier(const SystemdNotifier&) = delete;
  SystemdNotifier& operator=(const SystemdNotifier&) = delete;

  bool enabled() const { return fd_ >= 0; }
  /// Sends one notification; false (and nothing else) when it cannot be sent.
  bool Notify(const std::string& state);
  /// The watchdog interval systemd expects pings within, microseconds; 0 when none.
  int64_t watchdog_usec() const { return watchdog_usec_; }

 private:
  int fd_ = -1;
  std::string address_;
  int64_t watchdog_usec_ = 0;
};

}  // namespace handeye::daemon
