#pragma once

#include <fcntl.h>
#include <stdlib.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>
#include <catch2/catch.hpp>

#include "handeye/io/calibration_json.h"
#include "handeye/io/lcm_log.h"
#include "support/run_handeye.h"
#include "support/temp_dir.h"

namespace handeye::test {

/// A short version of config/scenarios/ur5e_chessboard.yaml: 10 stations, 10 fps, no
/// supersampling, so that `handeye synth` renders it in a few seconds.
inline std::string ShortChessboardScenario() {
  std::string text = Slurp(std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_chessboard.yaml");
  auto replace = [&text](const std::string& from, const std::string& to) {
    const size_t at = text.find(from);
    REQUIRE(at != std::string::npos);
    text.replace(at, from.size(), to);
  };
  replace("frame_rate_hz: 30", "frame_rate_hz: 10");
  replace("supersampling: 3", "supersampling: 1");
  replace("stations: 15", "stations: 10");
  replace("move_s: 1.5", "move_s: 1.0");
  return text;
}

/// A synthetic log and its truth, as `handeye synth` wrote them.
struct SynthLog {
  std::string scenario;  ///< path of the scenario (also the daemon's configuration)
  std::string log;       ///< synth.lcm
  std::string truth;     ///< truth.json
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();  ///< the true hand-eye transform
};

// `handeye synth scenario --out out`, which must succeed.
inline void RunSynth(const std::string& scenario, const std::string& out) {
  const RunResult r = Run(HANDEYE_BINARY, "synth " + scenario + " --out " + out);
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
}

// The log and truth `handeye synth scenario` wrote into `dir`.
inline SynthLog ReadSynthLog(const std::string& scenario, const std::filesystem::path& dir) {
  SynthLog s;
  s.scenario = scenario;
  s.log = (dir / "synth.lcm").string();
  s.truth = (dir / "truth.json").string();
  s.X = io::ParseCalibrationJson(Slurp(s.truth), s.truth).X;
  return s;
}

/// The log of the scenario file `scenario` rendered into `dir`, for one test alone.
inline SynthLog Synthesise(const TempDir& dir, const std::string& scenario) {
  RunSynth(scenario, dir.Path("out"));
  return ReadSynthLog(scenario, dir.Path("out"));
}

/// The log of the scenario file `scenario`, synthesised the first time its text is asked for.
/// Under ctest, HANDEYE_TEST_LOG_CACHE names a directory that ctest empties at the start of each
/// run (the fixture synth_log_cache): the test processes share it, so that a scenario is
/// rendered once per run however many tests read its log. Without it, once per test process.
/// Tests only read the files; a log to damage is copied first. The key is the scenario's
/// text: files it names by a relative path are not part of it.
inline SynthLog SharedSynthLog(const std::string& scenario) {
  static const TempDir own("handeye_synth");  // without the shared directory
  const std::string text = Slurp(scenario);
  REQUIRE(!text.empty());
  const char* shared = std::getenv("HANDEYE_TEST_LOG_CACHE");
  const std::filesystem::path root = shared != nullptr && *shared != '\0' ? shared : own.path();
  std::filesystem::create_directories(root);
  char key[32];
  std::snprintf(key, sizeof(key), "%016zx", std::hash<std::string>{}(text));
  const std::filesystem::path dir = root / key;
  // The first process to ask renders the log while the others wait on the lock; the log's
  // directory appears whole (renamed into place from a directory of its own), so its existence
  // says it is complete.
  struct Lock {
    int fd;
    ~Lock() {
      if (fd >= 0) ::close(fd);  // releases the flock, also when a REQUIRE throws
    }
  } lock{::open((root / (std::string(key) + ".lock")).c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0644)};
  REQUIRE(lock.fd >= 0);
  REQUIRE(::flock(lock.fd, LOCK_EX) == 0);
  if (!std::filesystem::exists(dir)) {
    std::string partial = (root / (std::string(key) + ".partial.XXXXXX")).string();
    REQUIRE(::mkdtemp(partial.data()) != nullptr);
    RunSynth(scenario, partial);
    std::filesystem::rename(partial, dir);
  }
  return ReadSynthLog(scenario, dir);
}

inline const SynthLog& ShortChessboardLog() {
  static const TempDir dir("handeyed_synth");  // removed when the test process ends
  static const SynthLog log = SharedSynthLog(dir.Write("scenario.yaml", ShortChessboardScenario()));
  return log;
}

/// The log of config/scenarios/NAME.yaml as shipped.
inline const SynthLog& ScenarioLog(const std::string& name) {
  static std::map<std::string, SynthLog> logs;
  auto it = logs.find(name);
  if (it == logs.end()) {
    const std::string scenario = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/" + name + ".yaml";
    it = logs.emplace(name, SharedSynthLog(scenario)).first;
  }
  return it->second;
}

/// Copies the events of `in` to `out` in replay order, passing each through `edit`, which may
/// drop it (return false), change it, or write more events itself.
inline void RewriteLog(const std::string& in, const std::string& out,
                       const std::function<bool(io::LogEvent*, io::LogWriter*)>& edit) {
  io::LogReader reader(in);
  io::LogWriter writer(out);
  io::LogEvent event;
  for (size_t i = 0; i < reader.size(); ++i) {
    const io::LogEventInfo& info = reader.Info(i);
    event.utime = info.utime;
    event.channel = info.channel;
    reader.ReadData(i, &event.data);
    if (edit(&event, &writer)) {
      writer.Write(event.utime, event.channel, event.data.data(), event.data.size());
    }
  }
  writer.Close();
}

}  // namespace handeye::test
