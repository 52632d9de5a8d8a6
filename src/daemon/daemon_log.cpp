#include "daemon_log.h"

namespace handeye::daemon {

Log::Level Log::ParseLevel(const std::string& name) {
  if (name == "error") return Level::kError;
  if (name == "warning") return Level::kWarning;
  if (name == "debug") return Level::kDebug;
  return Level::kInfo;
}

void Log::Write(Level level, const std::string& text) {
  if (static_cast<int>(level) > static_cast<int>(level_)) return;
  static const char* const kNames[] = {"error", "warning", "info", "debug"};
  *out_ << "handeyed: " << kNames[static_cast<int>(level)] << ": " << text << std::endl;
}

void Log::Repeated(const std::string& kind, const std::string& text, int64_t now_utime,
                   int64_t interval_us) {
  Kind& k = kinds_[kind];
  if (k.written && now_utime - k.last_written_utime < interval_us) {
    ++k.suppressed;
    return;
  }
  std::string line = text;
  if (k.suppressed > 0) {
    line += " (and " + std::to_string(k.suppressed) + " more " + kind + " since the last report)";
  }
  Warning(line);
  k.written = true;
  k.last_written_utime = now_utime;
  k.suppressed = 0;
}

}  // namespace handeye::daemon
