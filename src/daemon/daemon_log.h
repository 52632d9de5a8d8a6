#pragma once

#include <cstdint>
#include <map>
#include <ostream>
#include <string>

namespace handeye::daemon {

/// Plain lines on stderr for journald: "handeyed: <level>: <text>", no colours.
class Log {
 public:
  enum class Level { kError = 0, kWarning = 1, kInfo = 2, kDebug = 3 };
  /// "error", "warning", "info" or "debug"; anything else is info.
  static Level ParseLevel(const std::string& name);

  Log(std::ostream* out, Level level) : out_(out), level_(level) {}
  void Write(Level level, const std::string& text);
  void Error(const std::string& text) { Write(Level::kError, text); }
  void Warning(const std::string& text) { Write(Level::kWarning, text); }
  void Info(const std::string& text) { Write(Level::kInfo, text); }
  void Debug(const std::string& text) { Write(Level::kDebug, text); }

  /// A problem that can repeat per message (a garbage message, a NaN joint state): the first
  /// of each kind is written at once, later ones at most once per interval_us (bus clock) as
  /// one line with their count, never once per message.
  void Repeated(const std::string& kind, const std::string& text, int64_t now_utime,
                int64_t interval_us = 10'000'000);

 private:
  struct Kind {
    int64_t last_written_utime = 0;
    int64_t suppressed = 0;
    bool written = false;
  };
  std::ostream* out_;
  Level level_;
  std::map<std::string, Kind> kinds_;
};

}  // namespace handeye::daemon
