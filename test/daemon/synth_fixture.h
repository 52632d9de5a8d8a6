#pragma once

#include <filesystem>
#include <functional>
#include <map>
#include <memory>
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

/// A synthetic log written once per test process (kept until the process ends).
struct SynthLog {
  std::string scenario;  ///< path of the scenario (also the daemon's configuration)
  std::string log;       ///< synth.lcm
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();  ///< the true hand-eye transform
};

// Synthesises the scenario file `scenario` into `dir` (handeye synth) and reads the truth.
inline SynthLog Synthesise(const TempDir& dir, const std::string& scenario) {
  SynthLog s;
  s.scenario = scenario;
  const RunResult r = Run(HANDEYE_BINARY, "synth " + s.scenario + " --out " + dir.Path("out"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  s.log = dir.Path("out/synth.lcm");
  s.X = io::ParseCalibrationJson(Slurp(dir.Path("out/truth.json")), "truth.json").X;
  return s;
}

inline const SynthLog& ShortChessboardLog() {
  static const TempDir dir("handeyed_synth");  // removed when the test process ends
  static const SynthLog log = Synthesise(dir, dir.Write("scenario.yaml", ShortChessboardScenario()));
  return log;
}

/// The log of config/scenarios/NAME.yaml as shipped, written once per test process and name.
inline const SynthLog& ScenarioLog(const std::string& name) {
  static std::map<std::string, std::pair<std::unique_ptr<TempDir>, SynthLog>> logs;
  auto it = logs.find(name);
  if (it == logs.end()) {
    auto dir = std::make_unique<TempDir>("handeyed_" + name);
    SynthLog log =
        Synthesise(*dir, std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/" + name + ".yaml");
    it = logs.emplace(name, std::make_pair(std::move(dir), std::move(log))).first;
  }
  return it->second.second;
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
