#include "daemon.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>
#include <sstream>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>

#include "daemon_log.h"
#include "frame_capture.h"
#include "handeye/core/lie.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/daemon_state.h"
#include "handeye/io/lcm_bus.h"
#include "handeye/io/lcm_log.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/io/lcm_outputs.h"
#include "handeye/io/scenario_file.h"
#include "support/matchers.h"
#include "support/network.h"
#include "support/run_handeye.h"
#include "support/synth_log.h"
#include "support/temp_dir.h"
#include "support/video_file.h"
#include "handeye/vision/image_codec.h"
#include "handeye/vision/video_source.h"

namespace handeye::daemon {
namespace {

using test::RewriteLog;
using test::ShortChessboardLog;
using test::Slurp;
using test::TempDir;

// The accuracy the daemon must reach on the synthetic log (documented synthetic noise: 1.5
// grey levels of pixel noise, 1e-5 rad encoder noise): 0.1 deg and 1 mm.
constexpr double kRotationTolRad = 0.1 * M_PI / 180.0;
constexpr double kTranslationTolM = 1e-3;

// What one replay published, decoded from its record log.
struct Published {
  std::vector<io::EstimateMessage> estimates;
  std::vector<io::ConditioningMessage> conditioning;
  std::vector<io::StatusMessage> statuses;
  std::string log_text;
};

Published ReadPublished(const std::string& record) {
  Published p;
  io::LogReader reader(record);
  std::vector<uint8_t> data;
  for (size_t i = 0; i < reader.size(); ++i) {
    reader.ReadData(i, &data);
    const std::string& channel = reader.Info(i).channel;
    if (channel == "HANDEYE_ESTIMATE") {
      const auto e = io::DecodeEstimate(data.data(), data.size());
      REQUIRE(e.ok());
      p.estimates.push_back(e.value);
    } else if (channel == "HANDEYE_CONDITIONING") {
      const auto c = io::DecodeConditioning(data.data(), data.size());
      REQUIRE(c.ok());
      p.conditioning.push_back(c.value);
    } else if (channel == "HANDEYE_STATUS") {
      const auto s = io::DecodeStatus(data.data(), data.size());
      REQUIRE(s.ok());
      p.statuses.push_back(s.value);
    }
  }
  return p;
}

// Replays `log` through a Daemon in this process, as `handeyed --replay` does.
struct ReplayRun {
  Published published;
  std::string log_text;
  DaemonCounters counters;
  pipeline::StationTakerCounters taker;
  io::StatusMessage status;
  std::vector<core::Station> stations;
  pipeline::EstimatorUpdate latest;
};

ReplayRun Replay(const std::string& config_path, const std::string& log, const std::string& state_dir,
                 const std::string& record, RefinementMode mode = RefinementMode::kInline) {
  const io::Scenario config = io::ReadScenarioFile(config_path, io::ScenarioUse::kConfiguration);
  io::LogReplayOptions ro;
  ro.record_path = record;
  io::LogReplayBus bus(log, ro);
  std::ostringstream text;
  Log daemon_log(&text, Log::Level::kInfo);
  Daemon d(config, &bus, state_dir, &daemon_log, mode);
  d.Start();
  while (bus.HandleOne(0) >= 0) d.Tick();
  d.Stop();
  bus.CloseRecord();
  ReplayRun r;
  r.published = ReadPublished(record);
  r.log_text = text.str();
  r.counters = d.counters();
  r.taker = d.taker().counters();
  r.status = d.CurrentStatus();
  r.stations = d.estimator().stations();
  r.latest = d.estimator().latest();
  return r;
}

// Replays the shipped scenario `name` (synthesised once per ctest run); *synth is its log.
ReplayRun ReplayScenario(const std::string& name, const test::SynthLog** synth) {
  *synth = &test::ScenarioLog(name);
  TempDir dir("handeyed_" + name);
  ReplayRun r = Replay((*synth)->scenario, (*synth)->log, dir.Path("state"), dir.Path("o.lcm"));
  INFO(r.log_text);
  REQUIRE(!r.published.estimates.empty());
  return r;
}

TEST_CASE("a replayed synthetic log converges to the truth and is published on every channel",
          "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_replay");
  const ReplayRun r = Replay(synth.scenario, synth.log, dir.Path("state"), dir.Path("out.lcm"));
  INFO(r.log_text);
  REQUIRE(r.stations.size() >= 9);
  REQUIRE(r.published.estimates.size() == r.stations.size());
  REQUIRE(r.published.conditioning.size() == r.stations.size());
  const io::EstimateMessage& last = r.published.estimates.back();
  CHECK(last.status == io::EstimateStatus::kConverged);
  CHECK(last.solver == io::EstimateSolver::kRefined);
  CHECK(last.sequence == static_cast<int64_t>(r.stations.size()));
  CHECK_THAT(last.X, test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
  // The estimate starts initialising and, once converged, stays so on clean data.
  CHECK(r.published.estimates.front().status == io::EstimateStatus::kInitialising);
  bool converged = false;
  for (const io::EstimateMessage& e : r.published.estimates) {
    if (converged) CHECK(e.status == io::EstimateStatus::kConverged);
    converged = converged || e.status == io::EstimateStatus::kConverged;
  }
  const io::ConditioningMessage& c = r.published.conditioning.back();
  CHECK(c.rotation_observability == io::ObservableCode::kFull);
  CHECK(c.translation_observability == io::ObservableCode::kFull);
  CHECK(c.translation_stddev_m.maxCoeff() < 1e-3);
  // Once the rotation is known, the advised next motion: a unit axis, an angle up to the
  // configured 30 degrees.
  CHECK(std::abs(c.next_rotation_axis_ee.norm() - 1.0) < 1e-9);
  CHECK(c.next_rotation_angle_rad > 0.0);
  CHECK(c.next_rotation_angle_rad <= 30.0 * M_PI / 180.0 + 1e-12);
  CHECK(r.published.conditioning.front().next_rotation_angle_rad == 0.0);
  // A heartbeat per second of log, and more on changes.
  io::LogReader reader(synth.log);
  const double seconds = 1e-6 * static_cast<double>(reader.Info(reader.size() - 1).utime - reader.Info(0).utime);
  CHECK(static_cast<double>(r.published.statuses.size()) >= seconds);
  CHECK(r.published.statuses.back().frames_received == r.counters.frames_received);
  // calibration.json holds the published estimate.
  const io::CalibrationReport report =
      io::ParseCalibrationJson(Slurp(dir.Path("state/calibration.json")), "calibration.json");
  CHECK(report.status == core::HandEyeSolution::Status::kFull);
  CHECK_THAT(report.X, test::IsometryNear(last.X, 1e-9, 1e-9));
  CHECK(report.stations_total == static_cast<int64_t>(r.stations.size()));
  // Station counts agree across the channels; nothing undetermined reads as known exactly.
  CHECK(last.stations_used + last.stations_rejected == static_cast<int32_t>(r.stations.size()));
  CHECK(r.published.statuses.back().stations == static_cast<int32_t>(r.stations.size()));
  CHECK(r.published.statuses.back().estimate_status == io::EstimateStatus::kConverged);
  CHECK(r.published.statuses.back().note.empty());
  const io::EstimateMessage& first = r.published.estimates.front();
  CHECK(std::isnan(first.covariance(0, 0)));
  CHECK(std::isnan(first.covariance(5, 5)));
  CHECK(std::isnan(r.published.conditioning.front().rotation_stddev_rad.x()));
  CHECK(last.covariance.allFinite());
}

TEST_CASE("with the refinement on the worker, each station's linear estimate is published at "
          "once and refined ones follow, ending where the inline replay ends",
          "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_worker");
  const ReplayRun r = Replay(synth.scenario, synth.log, dir.Path("state"), dir.Path("out.lcm"),
                             RefinementMode::kWorker);
  const ReplayRun inline_run =
      Replay(synth.scenario, synth.log, dir.Path("state-inline"), dir.Path("inline.lcm"));
  INFO(r.log_text);
  REQUIRE(r.stations.size() == inline_run.stations.size());
  // The first estimate of each station is its quick one, published with it: linear, and
  // claiming no more than the refinement before it said (nor converged before any).
  std::set<int64_t> seen;
  int quick = 0;
  int refined = 0;
  io::EstimateStatus ceiling = io::EstimateStatus::kPartial;
  auto rank = [](io::EstimateStatus s) {
    return s == io::EstimateStatus::kConverged ? 2 : s == io::EstimateStatus::kPartial ? 1 : 0;
  };
  for (const io::EstimateMessage& e : r.published.estimates) {
    if (seen.insert(e.utime).second) {
      ++quick;
      CHECK(e.solver == io::EstimateSolver::kLinear);
      CHECK(rank(e.status) <= rank(ceiling));
    } else {
      ++refined;
      ceiling = e.status;
    }
  }
  CHECK(quick == static_cast<int>(r.stations.size()));
  CHECK(refined >= 1);
  CHECK(refined <= quick);
  // The last estimate is the refinement over every station: that of the inline replay.
  const io::EstimateMessage& last = r.published.estimates.back();
  const io::EstimateMessage& last_inline = inline_run.published.estimates.back();
  CHECK(last.solver == io::EstimateSolver::kRefined);
  CHECK(last.status == io::EstimateStatus::kConverged);
  CHECK(last.stations_used == last_inline.stations_used);
  CHECK_THAT(last.X, test::IsometryNear(last_inline.X, 1e-9, 1e-9));
  CHECK_THAT(last.X, test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
  // The status reports the refined estimate.
  CHECK(r.status.estimate_status == io::EstimateStatus::kConverged);
  CHECK(r.status.station_queue_depth == 0);
}

TEST_CASE("eye-to-hand and planar and pure-translation logs give what Table 1 allows", "[daemon]") {
  SECTION("eye-to-hand: a camera on a tripod, the board on the flange, converges") {
    const test::SynthLog* log = nullptr;
    const ReplayRun r = ReplayScenario("panda_eye_to_hand", &log);
    const test::SynthLog& synth = *log;
    INFO(r.log_text);
    const io::EstimateMessage& last = r.published.estimates.back();
    CHECK(last.setup == core::Setup::kEyeToHand);
    CHECK(last.status == io::EstimateStatus::kConverged);
    CHECK_THAT(last.X, test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
  }
  SECTION("one rotation axis: partial, the translation free along that axis") {
    const test::SynthLog* log = nullptr;
    const ReplayRun r = ReplayScenario("ur5e_single_axis", &log);
    const test::SynthLog& synth = *log;
    INFO(r.log_text);
    const io::EstimateMessage& last = r.published.estimates.back();
    const io::ConditioningMessage& c = r.published.conditioning.back();
    CHECK(last.status == io::EstimateStatus::kPartial);
    CHECK(c.rotation_observability == io::ObservableCode::kFull);
    CHECK(c.translation_observability == io::ObservableCode::kLine);
    // The free axis is the common rotation axis of the stations, in the flange frame.
    const Eigen::AngleAxisd first_motion(
        r.stations.front().T_base_ee.linear().transpose() * r.stations.back().T_base_ee.linear());
    CHECK(std::abs(c.free_axis.dot(first_motion.axis())) > std::cos(2.0 * M_PI / 180.0));
    CHECK(core::RotationAngle(synth.X.linear().transpose() * last.X.linear()) < kRotationTolRad);
    // What is determined, t_perp, is right; along the free axis nothing is claimed.
    const Eigen::Vector3d d = synth.X.translation() - last.X.translation();
    CHECK((d - c.free_axis.dot(d) * c.free_axis).norm() < kTranslationTolM);
    CHECK(r.published.statuses.back().note.find("axis") != std::string::npos);
  }
  SECTION("pure translations: the rotation only") {
    const test::SynthLog* log = nullptr;
    const ReplayRun r = ReplayScenario("ur5e_pure_translation", &log);
    const test::SynthLog& synth = *log;
    INFO(r.log_text);
    const io::EstimateMessage& last = r.published.estimates.back();
    const io::ConditioningMessage& c = r.published.conditioning.back();
    CHECK(last.status == io::EstimateStatus::kPartial);
    CHECK(c.rotation_observability == io::ObservableCode::kFull);
    CHECK(c.translation_observability == io::ObservableCode::kNone);
    CHECK(std::isnan(last.covariance(3, 3)));
    CHECK(std::isnan(c.translation_stddev_m.x()));
    const double sigma = std::sqrt(last.covariance.topLeftCorner<3, 3>().trace());
    CHECK(core::RotationAngle(synth.X.linear().transpose() * last.X.linear()) < 3.0 * sigma);
  }
}

TEST_CASE("handeye monitor prints one line per published estimate, with the error to the truth",
          "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_monitor");
  const ReplayRun r = Replay(synth.scenario, synth.log, dir.Path("state"), dir.Path("out.lcm"));
  io::CalibrationReport truth;
  truth.X = synth.X;
  const std::string truth_path = dir.Write("truth.json", io::ToJson(truth));
  // A garbage message on the estimate channel is counted, not printed as an estimate.
  const std::string recorded = dir.Path("with_garbage.lcm");
  bool inserted = false;
  RewriteLog(dir.Path("out.lcm"), recorded, [&inserted](io::LogEvent* event, io::LogWriter* out) {
    if (event->channel == "HANDEYE_ESTIMATE" && !inserted) {
      const uint8_t garbage[3] = {1, 2, 3};
      out->Write(event->utime, event->channel, garbage, sizeof(garbage));
      inserted = true;
    }
    return true;
  });
  const test::RunResult m =
      test::Run(HANDEYE_BINARY, "monitor --log " + recorded + " --truth " + truth_path);
  INFO(m.output);
  CHECK(m.exit_code == 0);
  size_t lines = 0;
  size_t with_truth = 0;
  std::istringstream in(m.output);
  for (std::string line; std::getline(in, line);) {
    if (line.find(" #") == std::string::npos) continue;
    ++lines;
    if (line.find("vs truth") != std::string::npos) ++with_truth;
  }
  CHECK(lines == r.published.estimates.size());
  CHECK(with_truth >= 1);
  CHECK(m.output.find("1 undecodable") != std::string::npos);
  CHECK(m.output.find("last: converged") != std::string::npos);
  CHECK(m.output.find("X not determined yet") != std::string::npos);
  // Bad arguments are refused with exit status 2.
  CHECK(test::Run(HANDEYE_BINARY, "monitor --log " + dir.Path("missing.lcm")).exit_code == 2);
}

TEST_CASE("a replay is deterministic: the same log gives the same published bytes", "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_determinism");
  Replay(synth.scenario, synth.log, dir.Path("a"), dir.Path("a.lcm"));
  Replay(synth.scenario, synth.log, dir.Path("b"), dir.Path("b.lcm"));
  // The status carries latencies measured on the wall clock; estimates and conditioning must
  // match to the byte.
  const Published a = ReadPublished(dir.Path("a.lcm"));
  const Published b = ReadPublished(dir.Path("b.lcm"));
  REQUIRE(a.estimates.size() == b.estimates.size());
  for (size_t i = 0; i < a.estimates.size(); ++i) {
    CHECK(io::EncodeEstimate(a.estimates[i]) == io::EncodeEstimate(b.estimates[i]));
    CHECK(io::EncodeConditioning(a.conditioning[i]) == io::EncodeConditioning(b.conditioning[i]));
  }
}

TEST_CASE("stopped halfway and started again on its state, the daemon ends where one run ends",
          "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_restart");
  const ReplayRun whole = Replay(synth.scenario, synth.log, dir.Path("whole"), dir.Path("whole.lcm"));
  // Split in the middle of the log: the first half ends the first run (state saved as on
  // SIGTERM), the second run starts from that state.
  io::LogReader reader(synth.log);
  const int64_t middle = (reader.Info(0).utime + reader.Info(reader.size() - 1).utime) / 2;
  RewriteLog(synth.log, dir.Path("first.lcm"), [&](io::LogEvent* e, io::LogWriter*) { return e->utime < middle; });
  RewriteLog(synth.log, dir.Path("second.lcm"), [&](io::LogEvent* e, io::LogWriter*) { return e->utime >= middle; });
  const ReplayRun first = Replay(synth.scenario, dir.Path("first.lcm"), dir.Path("split"), dir.Path("1.lcm"));
  REQUIRE(first.stations.size() >= 3);
  REQUIRE(std::filesystem::exists(dir.Path("split/state.json")));
  const ReplayRun second = Replay(synth.scenario, dir.Path("second.lcm"), dir.Path("split"), dir.Path("2.lcm"));
  INFO(second.log_text);
  CHECK(second.log_text.find("restored " + std::to_string(first.stations.size()) + " stations") !=
        std::string::npos);
  // The station at the split may be lost (its still period straddles it); none is doubled.
  CHECK(second.stations.size() + 1 >= whole.stations.size());
  CHECK(second.stations.size() <= whole.stations.size());
  CHECK(second.published.estimates.back().sequence > first.published.estimates.back().sequence);
  CHECK_THAT(second.published.estimates.back().X,
             test::IsometryNear(whole.published.estimates.back().X, 0.02 * M_PI / 180.0, 2e-4));
  CHECK_THAT(second.published.estimates.back().X,
             test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
}

TEST_CASE("SIGKILL at any moment loses at most the stations since the last write and never the state file",
          "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_sigkill");
  const ReplayRun whole = Replay(synth.scenario, synth.log, dir.Path("whole"), dir.Path("whole.lcm"));
  int kills = 0;
  for (const size_t kill_after : {size_t{2}, size_t{5}, size_t{7}}) {
    const std::string state_dir = dir.Path("run" + std::to_string(kill_after));
    const std::string state_file = state_dir + "/state.json";
    const pid_t pid = ::fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
      const int null = ::open("/dev/null", O_WRONLY);
      if (null >= 0) ::dup2(null, 2);  // its log is not what this test reads
      ::execl(HANDEYED_BINARY, HANDEYED_BINARY, "--config", synth.scenario.c_str(), "--replay",
              synth.log.c_str(), "--state-dir", state_dir.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    // Killed as soon as the state on disk holds kill_after stations: mid-calibration, often
    // mid-write of the next state.
    bool killed = false;
    for (int i = 0; i < 200000 && !killed; ++i) {
      std::error_code error;
      if (std::filesystem::exists(state_file, error)) {
        const io::DaemonState state = io::ParseDaemonState(Slurp(state_file), state_file);
        if (state.stations.size() >= kill_after) killed = ::kill(pid, SIGKILL) == 0;
      }
      if (!killed) std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
    int status = 0;
    REQUIRE(::waitpid(pid, &status, 0) == pid);
    if (!killed || !WIFSIGNALED(status)) continue;  // it finished first: nothing to test here
    ++kills;
    // The file on disk is a good state, whatever the moment of the kill.
    const io::DaemonState saved = io::ParseDaemonState(Slurp(state_file), state_file);
    INFO("killed after " << saved.stations.size() << " saved stations");
    REQUIRE(saved.stations.size() >= kill_after);
    // Started again on the rest of the log, it ends where one run ends.
    const int64_t resume = saved.stations.back().utime;
    RewriteLog(synth.log, state_dir + ".rest.lcm",
               [resume](io::LogEvent* e, io::LogWriter*) { return e->utime > resume; });
    const ReplayRun rest = Replay(synth.scenario, state_dir + ".rest.lcm", state_dir, state_dir + ".out.lcm");
    INFO(rest.log_text);
    CHECK(rest.log_text.find("restored " + std::to_string(saved.stations.size()) + " stations") !=
          std::string::npos);
    CHECK(rest.stations.size() <= whole.stations.size());
    CHECK(rest.stations.size() + 1 >= whole.stations.size());
    CHECK_THAT(rest.published.estimates.back().X,
               test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
  }
  CHECK(kills >= 2);  // the replay is slow enough to be caught mid-run
}

TEST_CASE("a corrupted or foreign state file is moved aside and the daemon starts fresh",
          "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_corrupt");
  const ReplayRun good = Replay(synth.scenario, synth.log, dir.Path("state"), dir.Path("a.lcm"));
  const std::string state = dir.Path("state/state.json");
  const std::string text = Slurp(state);
  const std::string damaged = GENERATE(as<std::string>{}, "garbage", "flip", "truncate", "foreign", "up to scale");
  std::string bad = text;
  if (damaged == "garbage") bad = "\x01\x02 not json";
  if (damaged == "flip") bad[bad.size() / 2] = bad[bad.size() / 2] == '1' ? '2' : '1';
  if (damaged == "truncate") bad = text.substr(0, text.size() / 3);
  if (damaged == "foreign") bad = "{\"format\": \"something-else\", \"version\": 1}";
  if (damaged == "up to scale") {  // a sound state of the targetless mode, not to be mixed with a target's
    io::DaemonState targetless = io::ParseDaemonState(text, state);
    targetless.metric = false;
    bad = io::DaemonStateToJson(targetless);
  }
  test::TempDir fresh("handeyed_corrupt_fresh");
  std::filesystem::create_directories(fresh.Path("state"));
  fresh.Write("state/state.json", bad);
  // An empty log: only the start-up is exercised.
  io::LogWriter(fresh.Path("empty.lcm")).Close();
  const ReplayRun r = Replay(synth.scenario, fresh.Path("empty.lcm"), fresh.Path("state"), fresh.Path("out.lcm"));
  INFO(damaged << ": " << r.log_text);
  CHECK(r.stations.empty());
  CHECK(std::filesystem::exists(fresh.Path("state/state.json.corrupt")));
  CHECK(Slurp(fresh.Path("state/state.json.corrupt")) == bad);
  CHECK(r.log_text.find("state file unusable") != std::string::npos);
  CHECK(r.log_text.find("moved to") != std::string::npos);
  if (damaged == "up to scale") {
    CHECK(r.log_text.find("the state's camera poses are up to scale (the targetless mode), the configuration is "
                          "the target mode") != std::string::npos);
  }
  // The good state of the first run parses back to its stations.
  CHECK(io::ParseDaemonState(text, state).stations.size() == good.stations.size());
}

TEST_CASE("a targetless daemon keeps its state up to scale and moves a metric one aside", "[daemon][targetless]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_state_scale");
  const ReplayRun good = Replay(synth.scenario, synth.log, dir.Path("metric"), dir.Path("a.lcm"));
  REQUIRE(!good.stations.empty());
  CHECK_THAT(Slurp(dir.Path("metric/state.json")), Catch::Contains("\"scale\": \"metric\""));
  // Only the start-up: an empty log, the shipped targetless configuration, the target's state.
  io::LogWriter(dir.Path("empty.lcm")).Close();
  const std::string targetless = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_targetless.yaml";
  const ReplayRun r = Replay(targetless, dir.Path("empty.lcm"), dir.Path("metric"), dir.Path("b.lcm"));
  INFO(r.log_text);
  CHECK(r.stations.empty());
  CHECK_THAT(r.log_text, Catch::Contains("the state's camera poses are metric (the target mode), the configuration "
                                         "is the targetless mode"));
  CHECK(std::filesystem::exists(dir.Path("metric/state.json.corrupt")));
  // What it saved on stopping is its own kind, and it starts on it again.
  CHECK_THAT(Slurp(dir.Path("metric/state.json")), Catch::Contains("\"scale\": \"unknown\""));
  const ReplayRun again = Replay(targetless, dir.Path("empty.lcm"), dir.Path("metric"), dir.Path("c.lcm"));
  CHECK_THAT(again.log_text, Catch::Contains("restored 0 stations"));
}

TEST_CASE("bad input on every channel is counted by kind and never enters the estimate",
          "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_faults");
  int garbage = 0, truncated = 0, nan_states = 0, wrong_count = 0, dropped = 0, duplicated = 0,
      swapped = 0, future = 0, absurd = 0, gap = 0;
  io::LogReader reader(synth.log);
  const int64_t first = reader.Info(0).utime;
  const int64_t last = reader.Info(reader.size() - 1).utime;
  // The camera stops for 12 % of the log (about 2 s), in its second half.
  const int64_t gap_begin = first + (last - first) * 55 / 100;
  const int64_t gap_end = first + (last - first) * 67 / 100;
  std::vector<uint8_t> held_image;
  int64_t held_utime = 0;
  int image_index = 0, joint_index = 0;
  RewriteLog(synth.log, dir.Path("faulty.lcm"), [&](io::LogEvent* e, io::LogWriter* w) {
    if (e->channel == "CAMERA") {
      if (e->utime >= gap_begin && e->utime < gap_end) {
        ++gap;
        return false;
      }
      ++image_index;
      if (image_index == 40) {  // an image claiming an absurd size
        io::DecodeResult<vision::EncodedImage> image = io::DecodeImage(e->data.data(), e->data.size());
        REQUIRE(image.ok());
        image.value.width = 100000;
        image.value.height = 100000;
        const std::vector<uint8_t> a = io::EncodeImage(image.value);
        w->Write(e->utime, e->channel, a.data(), a.size());
        ++absurd;
        return false;
      }
      if (image_index % 5 == 0) {  // 20 % of the frames lost
        ++dropped;
        return false;
      }
      if (image_index % 7 == 0) {  // a truncated image beside the real one
        w->Write(e->utime, e->channel, e->data.data(), e->data.size() / 2);
        ++truncated;
      }
      if (image_index % 11 == 0 && held_image.empty()) {  // reordered: this one comes late
        held_image = e->data;
        held_utime = e->utime;
        return false;
      }
      if (!held_image.empty()) {
        w->Write(e->utime, e->channel, e->data.data(), e->data.size());
        w->Write(e->utime, e->channel, held_image.data(), held_image.size());
        held_image.clear();
        ++swapped;
        (void)held_utime;
        return false;
      }
      return true;
    }
    if (e->channel == "JOINT_STATES") {
      ++joint_index;
      if (joint_index % 97 == 0) {  // garbage on the channel
        const std::vector<uint8_t> junk(37, 0xA5);
        w->Write(e->utime, e->channel, junk.data(), junk.size());
        ++garbage;
      }
      if (joint_index % 89 == 0) {  // a NaN joint state and one with a joint missing
        io::DecodeResult<robot::JointState> js = io::DecodeJointState(e->data.data(), e->data.size());
        REQUIRE(js.ok());
        robot::JointState nan_state = js.value;
        nan_state.positions[2] = std::numeric_limits<double>::quiet_NaN();
        nan_state.utime += 1;
        const std::vector<uint8_t> a = io::EncodeJointState(nan_state);
        w->Write(e->utime, e->channel, a.data(), a.size());
        ++nan_states;
        robot::JointState short_state = js.value;
        short_state.names.pop_back();
        short_state.positions.pop_back();
        if (!short_state.velocities.empty()) short_state.velocities.pop_back();
        if (!short_state.efforts.empty()) short_state.efforts.pop_back();
        short_state.utime += 2;
        const std::vector<uint8_t> b = io::EncodeJointState(short_state);
        w->Write(e->utime, e->channel, b.data(), b.size());
        ++wrong_count;
      }
      if (joint_index == 300) {  // stamped an hour ahead: a corrupted clock
        io::DecodeResult<robot::JointState> js = io::DecodeJointState(e->data.data(), e->data.size());
        REQUIRE(js.ok());
        js.value.utime += int64_t{3600} * 1000000;
        const std::vector<uint8_t> a = io::EncodeJointState(js.value);
        w->Write(e->utime, e->channel, a.data(), a.size());
        ++future;
      }
      if (joint_index % 53 == 0) {  // duplicated message
        w->Write(e->utime, e->channel, e->data.data(), e->data.size());
        ++duplicated;
      }
    }
    return true;
  });
  // Inputs silent for a second are said in the heartbeat.
  const std::string config =
      dir.Write("config.yaml", Slurp(synth.scenario) + "\ndaemon:\n  input_timeout_s: 1.0\n");
  const ReplayRun r = Replay(config, dir.Path("faulty.lcm"), dir.Path("state"), dir.Path("out.lcm"));
  INFO(r.log_text);
  REQUIRE(garbage > 0);
  REQUIRE(nan_states > 0);
  REQUIRE(swapped > 0);
  REQUIRE(future == 1);
  REQUIRE(absurd == 1);
  REQUIRE(gap > 0);
  CHECK(r.counters.rejected_decode >= garbage + truncated);
  // NaN, missing joint, the duplicate (stamp not increasing), the late frame, the stamp from
  // the future.
  CHECK(r.counters.rejected_invalid >= nan_states + wrong_count + duplicated + swapped + future);
  CHECK(r.log_text.find("ahead of the bus clock") != std::string::npos);
  CHECK(r.log_text.find("100000x100000 image, the camera's are 640x480") != std::string::npos);
  // The camera that stopped was said in the heartbeat while it was quiet, and no longer after.
  bool said = false;
  for (const io::StatusMessage& s : r.published.statuses) {
    said = said || s.note.rfind("no image for ", 0) == 0;
  }
  CHECK(said);
  CHECK(r.published.statuses.back().note.find("no image") == std::string::npos);
  CHECK(r.counters.rejected_invalid >=
        nan_states + wrong_count + duplicated + swapped + future + absurd);
  CHECK(r.status.rejected_decode == r.counters.rejected_decode);
  CHECK(r.status.rejected_invalid == r.counters.rejected_invalid);
  // Logged once per kind per interval, not once per message.
  size_t warnings = 0;
  for (size_t at = r.log_text.find("warning:"); at != std::string::npos;
       at = r.log_text.find("warning:", at + 1)) {
    ++warnings;
  }
  CHECK(warnings < static_cast<size_t>(garbage + nan_states + wrong_count + duplicated) / 2 + 5);
  // Still converges.
  REQUIRE(!r.published.estimates.empty());
  CHECK(r.published.estimates.back().status == io::EstimateStatus::kConverged);
  CHECK_THAT(r.published.estimates.back().X,
             test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
}

TEST_CASE("commands pause, resume, save and reset, and are acknowledged in status_t",
          "[daemon]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_commands");
  io::LogReader reader(synth.log);
  const int64_t t0 = reader.Info(0).utime;
  const int64_t t_end = reader.Info(reader.size() - 1).utime;
  auto command = [](io::CommandMessage::Command c, int64_t id, int64_t utime) {
    io::CommandMessage m;
    m.command = c;
    m.request_id = id;
    m.utime = utime;
    return io::EncodeCommand(m);
  };
  bool paused = false, resumed = false, reset = false;
  RewriteLog(synth.log, dir.Path("commands.lcm"), [&](io::LogEvent* e, io::LogWriter* w) {
    auto send = [&](io::CommandMessage::Command c, int64_t id) {
      const std::vector<uint8_t> b = command(c, id, e->utime);
      w->Write(e->utime, "HANDEYE_COMMAND", b.data(), b.size());
    };
    if (!paused && e->utime > t0 + 5'000'000) {
      send(io::CommandMessage::Command::kPause, 41);
      paused = true;
    }
    if (!resumed && e->utime > t0 + 9'000'000) {
      send(io::CommandMessage::Command::kResume, 42);
      resumed = true;
    }
    if (!reset && e->utime >= t_end) {
      send(io::CommandMessage::Command::kReset, 43);
      reset = true;
    }
    return true;
  });
  const ReplayRun r = Replay(synth.scenario, dir.Path("commands.lcm"), dir.Path("state"), dir.Path("out.lcm"));
  INFO(r.log_text);
  CHECK(r.counters.commands_received == 3);
  CHECK(r.counters.stations_paused >= 1);
  CHECK(r.status.last_request_id == 43);
  CHECK(r.stations.empty());  // the reset came last
  CHECK(io::ParseDaemonState(Slurp(dir.Path("state/state.json")), "state").stations.empty());
  bool saw_paused = false;
  for (const io::StatusMessage& s : r.published.statuses) saw_paused = saw_paused || s.paused;
  CHECK(saw_paused);
}

TEST_CASE("handeyed refuses a bad configuration with every problem and exit status 2",
          "[daemon]") {
  TempDir dir("handeyed_badconfig");
  const std::string config = dir.Write(
      "bad.yaml",
      "setup: eye-in-hand\nrobot: {dh: {convention: standard, joints: []}}\ncamera: {width: 0}\n"
      "daemon: {save_every: 0, bogus: 1}\n");
  const test::RunResult r = test::Run(HANDEYED_BINARY, "--config " + config + " --state-dir " + dir.Path("s"));
  INFO(r.output);
  CHECK(r.exit_code == 2);
  CHECK(r.output.find("bad.yaml:1: missing key 'scene'") != std::string::npos);
  CHECK(r.output.find("bad.yaml:3: 'camera.width' = 0 is outside") != std::string::npos);
  CHECK(r.output.find("bad.yaml:4: unknown key 'daemon.bogus'") != std::string::npos);
  CHECK(r.output.find("'daemon.save_every' = 0") != std::string::npos);
  CHECK(test::Run(HANDEYED_BINARY, "--version").output == std::string("handeyed ") + HANDEYE_VERSION + "\n");
  CHECK(test::Run(HANDEYED_BINARY, "").exit_code == 2);
}

TEST_CASE("a replayed file that is not an LCM log is said to be one, not replayed silently",
          "[daemon]") {
  TempDir dir("handeyed_notalog");
  const std::string junk = dir.Write("junk.lcm", std::string(20000, 'x'));
  const std::string config = std::string(HANDEYE_SOURCE_DIR) + "/config/handeyed.yaml";
  const test::RunResult r = test::Run(HANDEYED_BINARY, "--config " + config + " --replay " + junk +
                                                           " --state-dir " + dir.Path("s"));
  INFO(r.output);
  CHECK(r.exit_code == 0);
  CHECK(r.output.find("junk.lcm: no LCM events in the file") != std::string::npos);
  CHECK(r.output.find("junk.lcm: 1 stretch(es) of garbage or truncated data skipped") !=
        std::string::npos);
  CHECK(test::Run(HANDEYED_BINARY, "--config " + config + " --replay " + dir.Path("none.lcm") +
                                       " --state-dir " + dir.Path("s"))
            .exit_code == 2);
}

TEST_CASE("the documented default configuration is valid", "[daemon]") {
  const io::Scenario config = io::ReadScenarioFile(std::string(HANDEYE_SOURCE_DIR) + "/config/handeyed.yaml",
                                                   io::ScenarioUse::kConfiguration);
  CHECK(config.daemon.state_dir == "/var/lib/handeyed");
  CHECK(!config.has_hand_eye);
  CHECK(config.scene.chessboards.size() == 1);
}

// A datagram socket the test listens on as systemd would.
class NotifySocket {
 public:
  explicit NotifySocket(const std::string& path) : path_(path) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    REQUIRE(fd_ >= 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    REQUIRE(path.size() < sizeof(addr.sun_path));
    std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
    REQUIRE(::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0);
    timeval tv{0, 100'000};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  }
  ~NotifySocket() { ::close(fd_); }
  // Every datagram received within timeout_ms.
  std::vector<std::string> Receive(int timeout_ms) {
    std::vector<std::string> out;
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    char buffer[4096];
    while (std::chrono::steady_clock::now() < end) {
      const ssize_t n = ::recv(fd_, buffer, sizeof(buffer), 0);
      if (n > 0) out.emplace_back(buffer, static_cast<size_t>(n));
    }
    return out;
  }

 private:
  std::string path_;
  int fd_ = -1;
};

bool AnyStartsWith(const std::vector<std::string>& messages, const std::string& prefix) {
  for (const std::string& m : messages) {
    if (m.rfind(prefix, 0) == 0) return true;
  }
  return false;
}

TEST_CASE("handeyed tells systemd READY and pings the watchdog from its loop and saves on SIGTERM",
          "[daemon]") {
  TempDir dir("handeyed_notify");
  NotifySocket socket(dir.Path("notify"));
  const std::string config = std::string(HANDEYE_SOURCE_DIR) + "/config/handeyed.yaml";
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    ::setenv("NOTIFY_SOCKET", dir.Path("notify").c_str(), 1);
    ::setenv("WATCHDOG_USEC", "200000", 1);
    ::unsetenv("WATCHDOG_PID");
    const std::string state = dir.Path("state");
    ::execl(HANDEYED_BINARY, HANDEYED_BINARY, "--config", config.c_str(), "--lcm-url", "memq://",
            "--state-dir", state.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  const std::vector<std::string> first = socket.Receive(1500);
  CHECK(AnyStartsWith(first, "READY=1"));
  CHECK(AnyStartsWith(first, "WATCHDOG=1"));
  // A loop that does not run (stopped here; hung in the field) sends no pings, which is what
  // systemd's WatchdogSec= acts on.
  ::kill(pid, SIGSTOP);
  socket.Receive(150);  // what was in flight
  CHECK_FALSE(AnyStartsWith(socket.Receive(600), "WATCHDOG=1"));
  ::kill(pid, SIGCONT);
  CHECK(AnyStartsWith(socket.Receive(600), "WATCHDOG=1"));
  ::kill(pid, SIGTERM);
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
  CHECK(std::filesystem::exists(dir.Path("state/state.json")));
  CHECK(std::filesystem::exists(dir.Path("state/calibration.json")));
}

// Starts `argv` as a child process; its pid.
pid_t Spawn(const std::vector<std::string>& argv, const std::vector<std::string>& env = {}) {
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    for (const std::string& e : env) ::putenv(const_cast<char*>(e.c_str()));
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    ::execvp(args[0], args.data());
    ::_exit(127);
  }
  return pid;
}

int WaitExit(pid_t pid) {
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Hidden ([.]): multicast, so it runs only inside the private network namespace of the ctest
// daemon/udpm_live_in_netns (test/io/lcm_udpm_netns.sh).
TEST_CASE("live on udpm: handeyed converges on a log another process plays, a subscriber sees it",
          "[.][udpm]") {
  std::string others;
  const bool only_loopback = test::OnlyLoopback(&others);
  INFO("non-loopback interfaces: " << others);
  REQUIRE(only_loopback);
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_live");
  const std::string url = io::kDefaultLcmUrl;
  // The subscriber first, so that it misses nothing the daemon publishes.
  io::LcmBus bus(url);
  std::vector<io::EstimateMessage> estimates;
  std::vector<io::StatusMessage> statuses;
  bus.Subscribe("HANDEYE_ESTIMATE", [&estimates](const io::BusMessage& m) {
    const auto e = io::DecodeEstimate(m.data, m.size);
    if (e.ok()) estimates.push_back(e.value);
  });
  bus.Subscribe("HANDEYE_STATUS", [&statuses](const io::BusMessage& m) {
    const auto s = io::DecodeStatus(m.data, m.size);
    if (s.ok()) statuses.push_back(s.value);
  });
  NotifySocket notify(dir.Path("notify"));
  const pid_t daemon = Spawn({HANDEYED_BINARY, "--config", synth.scenario, "--lcm-url", url,
                              "--state-dir", dir.Path("state")},
                             {"NOTIFY_SOCKET=" + dir.Path("notify")});
  REQUIRE(AnyStartsWith(notify.Receive(3000), "READY=1"));
  // lcm-logplayer, the LCM tool, plays the log at 4x: stillness is judged on the messages'
  // stamps, so the daemon must only keep up.
  const pid_t player = Spawn({"lcm-logplayer", "--speed=4", "--lcm-url=" + url, synth.log});
  int player_status = -2;
  for (int i = 0; i < 1200 && player_status == -2; ++i) {  // at most 2 minutes
    bus.HandleOne(100);
    int status = 0;
    if (::waitpid(player, &status, WNOHANG) == player) {
      player_status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
  }
  REQUIRE(player_status == 0);
  for (int i = 0; i < 20; ++i) bus.HandleOne(100);  // what is still in flight
  ::kill(daemon, SIGTERM);
  CHECK(WaitExit(daemon) == 0);
  REQUIRE(estimates.size() >= 5);
  CHECK(estimates.back().status == io::EstimateStatus::kConverged);
  CHECK_THAT(estimates.back().X, test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
  // The heartbeat on the wall clock, about once a second of the (4x faster) playback.
  CHECK(statuses.size() >= 3);
  CHECK(statuses.back().rejected_decode == 0);
  // What it saved on SIGTERM is what it last published.
  const io::CalibrationReport report =
      io::ParseCalibrationJson(Slurp(dir.Path("state/calibration.json")), "calibration.json");
  CHECK_THAT(report.X, test::IsometryNear(estimates.back().X, 1e-9, 1e-9));
}

TEST_CASE("with track_target a replayed log converges to the truth as without, counted in status_t",
          "[daemon][tracking]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_tracking");
  const std::string config =
      dir.Write("tracking.yaml", Slurp(synth.scenario) + "daemon:\n  track_target: true\n");
  const ReplayRun plain = Replay(synth.scenario, synth.log, dir.Path("plain"), dir.Path("plain.lcm"));
  const ReplayRun r = Replay(config, synth.log, dir.Path("state"), dir.Path("out.lcm"));
  INFO(r.log_text);
  CHECK(r.stations.size() == plain.stations.size());
  REQUIRE(!r.published.estimates.empty());
  const io::EstimateMessage& last = r.published.estimates.back();
  CHECK(last.status == io::EstimateStatus::kConverged);
  CHECK_THAT(last.X, test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
  CHECK(plain.taker.frames_tracked == 0);
  CHECK(r.taker.frames_tracked > r.taker.frames / 2);
  CHECK(r.status.frames_tracked == r.taker.frames_tracked);
  CHECK(r.status.tracking_lost == r.taker.tracking_lost);
  CHECK(r.status.target_moving == r.taker.target_moving);
  CHECK(r.published.statuses.back().frames_tracked > 0);
}

TEST_CASE("an AprilTag board scenario converges to the truth", "[daemon]") {
  const test::SynthLog* log = nullptr;
  const ReplayRun r = ReplayScenario("ur5e_apriltag", &log);
  const test::SynthLog& synth = *log;
  INFO(r.log_text);
  REQUIRE(r.stations.size() >= 8);
  const io::EstimateMessage& last = r.published.estimates.back();
  CHECK(last.status == io::EstimateStatus::kConverged);
  CHECK_THAT(last.X, test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
  CHECK(r.taker.target_not_found == 0);
}

// The camera images of `log` as a video at `fps`: slot k (from the first image's stamp) holds
// the newest image at or before it, as a camera's stream would show a dropped frame's scene.
// Returns the first image's stamp.
int64_t WriteLogVideo(const std::string& log, const std::string& channel, double fps,
                      const std::string& path) {
  io::LogReader reader(log);
  std::vector<std::pair<int64_t, vision::GrayImage>> images;
  std::vector<uint8_t> data;
  for (size_t i = 0; i < reader.size(); ++i) {
    if (reader.Info(i).channel != channel) continue;
    reader.ReadData(i, &data);
    const auto image = io::DecodeImage(data.data(), data.size());
    REQUIRE(image.ok());
    images.emplace_back(image.value.utime, vision::Decode(image.value));
  }
  REQUIRE(images.size() >= 2);
  const int64_t t0 = images.front().first;
  const double period_us = 1e6 / fps;
  std::vector<vision::GrayImage> slots;
  size_t newest = 0;
  for (int k = 0; t0 + std::llround(k * period_us) <= images.back().first; ++k) {
    const int64_t t = t0 + std::llround(k * period_us);
    while (newest + 1 < images.size() && images[newest + 1].first <= t + 1000) ++newest;
    slots.push_back(images[newest].second);
  }
  test::WriteVideo(path, slots, fps);
  return t0;
}

TEST_CASE("live with a video file as the camera: frames stamped on capture and joint states "
          "over LCM converge to the truth",
          "[daemon][video]") {
  const test::SynthLog& synth = ShortChessboardLog();
  TempDir dir("handeyed_video");
  const io::Scenario scenario = io::ReadScenarioFile(synth.scenario, io::ScenarioUse::kConfiguration);
  const double fps = scenario.camera.frame_rate_hz;
  const int64_t t0 = WriteLogVideo(synth.log, scenario.camera.channel, fps, dir.Path("camera.avi"));
  // The daemon's configuration: the scenario's, its camera a video file beside it.
  const std::string config_path =
      dir.Write("config.yaml", Slurp(synth.scenario) + "\ndaemon:\n  image_source: video:camera.avi\n");
  const io::Scenario config = io::ReadScenarioFile(config_path, io::ScenarioUse::kConfiguration);
  REQUIRE(config.daemon.image_source == "video:" + dir.Path("camera.avi"));

  io::QueuedLcmBus bus("memq://", {{config.joint_states.channel, 500}, {config.camera.channel, 30}});
  std::ostringstream log_text;
  Log log(&log_text, Log::Level::kWarning);
  Daemon daemon(config, &bus, dir.Path("state"), &log, RefinementMode::kWorker);
  std::vector<io::EstimateMessage> estimates;
  bus.Subscribe(config.daemon.estimate_channel, [&estimates](const io::BusMessage& m) {
    const auto e = io::DecodeEstimate(m.data, m.size);
    if (e.ok()) estimates.push_back(e.value);
  });
  daemon.Start();
  // The camera and the robot start together: the video's first frame now, the joint states
  // restamped on the same clock and published as the robot driver would, at their own pace.
  FrameCapture capture(std::make_unique<vision::VideoSource>(
                           vision::VideoSourceSpec::Parse(config.daemon.image_source)),
                       &bus, config.camera.channel);
  const int64_t wall0 = bus.NowUtime();
  std::atomic<bool> played{false};
  std::thread robot([&] {
    io::LogReader reader(synth.log);
    std::vector<uint8_t> data;
    for (size_t i = 0; i < reader.size(); ++i) {
      if (reader.Info(i).channel != config.joint_states.channel) continue;
      reader.ReadData(i, &data);
      auto state = io::DecodeJointState(data.data(), data.size());
      if (!state.ok() || state.value.utime < t0) continue;
      state.value.utime = wall0 + (state.value.utime - t0);
      std::this_thread::sleep_for(std::chrono::microseconds(std::max<int64_t>(0, state.value.utime - bus.NowUtime())));
      const std::vector<uint8_t> bytes = io::EncodeJointState(state.value);
      bus.Publish(config.joint_states.channel, bytes.data(), bytes.size(), state.value.utime);
    }
    played = true;
  });
  std::optional<std::string> end;
  while (!played || !end) {
    bus.HandleOne(20);
    daemon.Tick();
    if (!end) end = capture.TakeEnd();
  }
  robot.join();
  for (int i = 0; i < 10; ++i) {  // what is still queued
    bus.HandleOne(20);
    daemon.Tick();
  }
  daemon.Stop();
  for (int i = 0; i < 5; ++i) bus.HandleOne(20);  // the estimates Stop published
  INFO(log_text.str());
  CHECK(*end == "video:" + dir.Path("camera.avi") + ": end of the file after " +
                    std::to_string(capture.frames()) + " frames");
  CHECK(daemon.counters().frames_received == capture.frames());
  CHECK(daemon.counters().rejected_invalid == 0);
  CHECK(daemon.counters().rejected_decode == 0);
  CHECK(daemon.taker().counters().stations >= 9);
  REQUIRE_FALSE(estimates.empty());
  const pipeline::EstimatorUpdate& refined = daemon.estimator().refined();
  CHECK(refined.status == io::EstimateStatus::kConverged);
  CHECK_THAT(refined.calibration.solution.X, test::IsometryNear(synth.X, kRotationTolRad, kTranslationTolM));
  CHECK_THAT(estimates.back().X, test::IsometryNear(refined.calibration.solution.X, 1e-9, 1e-9));
}

TEST_CASE("handeyed takes its images from a video file, says when it ends, and refuses one that "
          "does not fit the camera",
          "[daemon][video]") {
  TempDir dir("handeyed_video_cli");
  const std::string scenario = Slurp(std::string(HANDEYE_SOURCE_DIR) + "/config/handeyed.yaml");
  std::vector<vision::GrayImage> frames(15, vision::GrayImage{640, 480, std::vector<uint8_t>(640 * 480, 90)});
  test::WriteVideo(dir.Path("clip.avi"), frames, 30.0);
  std::vector<vision::GrayImage> small(3, vision::GrayImage{320, 240, std::vector<uint8_t>(320 * 240, 90)});
  test::WriteVideo(dir.Path("small.avi"), small, 30.0);
  auto with_source = [&](const std::string& name, const std::string& source) {
    std::string text = scenario;
    const std::string key = "image_source: lcm";
    REQUIRE(text.find(key) != std::string::npos);
    text.replace(text.find(key), key.size(), "image_source: " + source);
    return dir.Write(name, text);
  };
  // No robot here: the frames are received and counted, the end of the file said, no station.
  const std::string good = with_source("good.yaml", "video:clip.avi");
  const test::RunResult run = test::Run("timeout", "--preserve-status -s TERM 2 " + std::string(HANDEYED_BINARY) +
                                                       " --config " + good + " --lcm-url memq:// --state-dir " +
                                                       dir.Path("state"));
  INFO(run.output);
  CHECK(run.exit_code == 0);
  CHECK_THAT(run.output, Catch::Contains("video:" + dir.Path("clip.avi") +
                                         ": end of the file after 15 frames (15 frames captured); no more images"));
  CHECK_THAT(run.output, Catch::Contains("0 stations, 15 frames"));

  const test::RunResult small_run = test::Run(HANDEYED_BINARY, "--config " + with_source("small.yaml", "video:small.avi") +
                                                                   " --lcm-url memq:// --state-dir " + dir.Path("s2"));
  CHECK(small_run.exit_code == 2);
  CHECK_THAT(small_run.output, Catch::Contains("small.avi: 320x240 frames, but the camera section is 640x480"));
  const test::RunResult missing = test::Run(HANDEYED_BINARY, "--config " + with_source("missing.yaml", "v4l2:/dev/video-none") +
                                                                 " --lcm-url memq:// --state-dir " + dir.Path("s3"));
  CHECK(missing.exit_code == 2);
  CHECK_THAT(missing.output, Catch::Contains("v4l2:/dev/video-none: no such device"));
  const test::RunResult bad = test::Run(HANDEYED_BINARY, "--config " + with_source("bad.yaml", "camera0") +
                                                             " --lcm-url memq:// --state-dir " + dir.Path("s4"));
  CHECK(bad.exit_code == 2);
  CHECK_THAT(bad.output, Catch::Contains("'daemon.image_source' is 'camera0': use lcm, video:FILE or v4l2:DEVICE"));
}

}  // namespace
}  // namespace handeye::daemon

namespace handeye::daemon {
namespace {

// The targetless mode's bound (as for handeye calibrate --log): 0.3 deg and 3 mm.
constexpr double kTargetlessRotationTolRad = 0.3 * M_PI / 180.0;
constexpr double kTargetlessTranslationTolM = 3e-3;

// Measured (2026-12-17, inline): 0.005 deg and 0.07 mm from the truth with 41 of 42 stations,
// the predicted 1-sigma (root of the trace) 0.004 deg and 0.06 mm.
TEST_CASE("targetless: a replayed log without a target converges to the truth with its scale, "
          "segments and tracks in status_t",
          "[daemon][targetless]") {
  const test::SynthLog* synth = nullptr;
  const ReplayRun r = ReplayScenario("ur5e_targetless", &synth);
  INFO(r.log_text);
  const io::EstimateMessage& last = r.published.estimates.back();
  CHECK_FALSE(last.scale_known);
  CHECK(last.scale > 0.0);
  CHECK(last.scale_stddev > 0.0);
  CHECK(last.scale_stddev < 0.01 * last.scale);
  CHECK_THAT(last.X, test::IsometryNear(synth->X, kTargetlessRotationTolRad, kTargetlessTranslationTolM));
  // The reconstruction's joint covariance is in the sigma, and the residuals fit it.
  CHECK(last.status == io::EstimateStatus::kConverged);
  CHECK_THAT(r.log_text, Catch::Contains("reconstruction misfit"));
  // The covariance is updated once a twentieth of the stations lack it (a tenth may, core says).
  const core::RefinementResult& fit = r.latest.calibration.refinement;
  CHECK(10 * fit.correlated_stations >= 9 * static_cast<int>(r.latest.calibration.used.size()));
  CHECK(fit.correlated_variance_factor < 1.5);
  const Eigen::Vector3d rotation_error = core::LogSO3(synth->X.linear().transpose() * last.X.linear());
  const Eigen::Vector3d translation_error = last.X.translation() - synth->X.translation();
  CHECK(rotation_error.norm() < 3.0 * std::sqrt(last.covariance.topLeftCorner<3, 3>().trace()));
  CHECK(translation_error.norm() < 3.0 * std::sqrt(last.covariance.bottomRightCorner<3, 3>().trace()));
  // Each keyframe revises the reconstruction and the refinement follows: once the motions
  // determine X, every estimate published is refined (no quick linear one in between). None
  // is converged on fewer than daemon.targetless_min_stations (30).
  bool refined = false;
  for (const io::EstimateMessage& e : r.published.estimates) {
    if (e.status == io::EstimateStatus::kConverged) CHECK(e.stations_used >= 30);
    if (refined) CHECK(e.solver == io::EstimateSolver::kRefined);
    refined = refined || e.solver == io::EstimateSolver::kRefined;
  }
  CHECK(refined);
  CHECK(r.stations.size() >= 30);
  CHECK(r.status.keyframes == r.taker.keyframes);
  CHECK(r.status.keyframes >= static_cast<int64_t>(r.stations.size()));
  CHECK(r.status.tracks >= 150);
  CHECK(r.status.segments == 1);
  CHECK(r.status.segments_used == 1);
  CHECK(r.status.segment_reasons == std::vector<std::string>{"first keyframes"});
  CHECK(r.status.frames_tracked >= r.taker.frames - r.taker.frames_no_pose);
  CHECK(r.status.tracking_lost == 0);
  CHECK(r.status.tracker_state == io::StatusMessage::Tracker::kTracking);
  CHECK(r.latest.calibration.solution.scales.size() == 1);
}

// The chessboard routine's images without the target model (the seed's Experiment 1 in the
// daemon): the board's corners are the only structure, tracked, and their errors drift along
// the tracks. Whatever the daemon says along the way, a converged estimate must hold the truth
// within 3 sigma. Measured (2026-12-17, with handeyed --replay on its threads): with the
// independent-error pose covariance never converged, 0.070 deg and 2.25 mm off at the end (good
// features relative to the whole image's strongest corner, tried that day, made it say
// converged 2 mm off at 3.4 sigma); with the track-clustered one converged from 30 stations
// on, within 1.2 sigma in rotation and 2.0 in translation, ending 0.070 deg and 2.25 mm off.
TEST_CASE("targetless on the chessboard routine never says converged with the truth outside 3 sigma",
          "[daemon][targetless]") {
  const test::SynthLog& synth = test::ScenarioLog("ur5e_chessboard");
  TempDir dir("handeyed_chessboard_targetless");
  const std::string config = dir.Write("targetless.yaml", Slurp(synth.scenario) + "daemon:\n  mode: targetless\n");
  const ReplayRun r = Replay(config, synth.log, dir.Path("state"), dir.Path("o.lcm"));
  INFO(r.log_text);
  REQUIRE(r.published.estimates.size() >= 30);
  for (const io::EstimateMessage& e : r.published.estimates) {
    if (e.status != io::EstimateStatus::kConverged) continue;
    const Eigen::Vector3d rotation_error = core::LogSO3(synth.X.linear().transpose() * e.X.linear());
    const Eigen::Vector3d translation_error = e.X.translation() - synth.X.translation();
    INFO("estimate " << e.sequence);
    CHECK(rotation_error.norm() < 3.0 * std::sqrt(e.covariance.topLeftCorner<3, 3>().trace()));
    CHECK(translation_error.norm() < 3.0 * std::sqrt(e.covariance.bottomRightCorner<3, 3>().trace()));
  }
  // Whatever the status, the bounds of the targetless mode hold at the end.
  CHECK_THAT(r.published.estimates.back().X, test::IsometryNear(synth.X, kTargetlessRotationTolRad, kTargetlessTranslationTolM));
}

TEST_CASE("targetless with the reconstruction on its own thread ends where the inline replay ends",
          "[daemon][targetless]") {
  const test::SynthLog& synth = test::ScenarioLog("ur5e_targetless");
  TempDir dir("handeyed_targetless_worker");
  const ReplayRun threaded = Replay(synth.scenario, synth.log, dir.Path("state"), dir.Path("out.lcm"),
                                    RefinementMode::kWorker);
  const ReplayRun inline_run = Replay(synth.scenario, synth.log, dir.Path("state-inline"), dir.Path("inline.lcm"));
  INFO(threaded.log_text);
  REQUIRE(!threaded.published.estimates.empty());
  CHECK(threaded.stations.size() == inline_run.stations.size());
  CHECK(threaded.status.keyframes == inline_run.status.keyframes);
  const io::EstimateMessage& last = threaded.published.estimates.back();
  CHECK_THAT(last.X, test::IsometryNear(inline_run.published.estimates.back().X, 1e-9, 1e-9));
  CHECK(last.scale == Approx(inline_run.published.estimates.back().scale).epsilon(1e-9));
  CHECK(threaded.status.station_queue_depth == 0);
}

// A tiny CPU share holds the covariance updates and refinements back while the log plays as
// fast as it can; the stop waives it, so the last estimate still rests on a covariance of
// (almost) every station, and converges.
TEST_CASE("targetless on threads with a tiny CPU share still ends converged on the covariance",
          "[daemon][targetless]") {
  const test::SynthLog& synth = test::ScenarioLog("ur5e_targetless");
  TempDir dir("handeyed_targetless_budget");
  const std::string config =
      dir.Write("budget.yaml", Slurp(synth.scenario) + "daemon:\n  background_cpu_fraction: 0.01\n");
  const ReplayRun r = Replay(config, synth.log, dir.Path("state"), dir.Path("out.lcm"), RefinementMode::kWorker);
  INFO(r.log_text);
  REQUIRE(!r.published.estimates.empty());
  CHECK(r.published.estimates.back().status == io::EstimateStatus::kConverged);
  const core::RefinementResult& fit = r.latest.calibration.refinement;
  CHECK(20 * fit.correlated_stations >= 19 * static_cast<int>(r.latest.calibration.used.size()));
  CHECK_THAT(r.published.estimates.back().X, test::IsometryNear(synth.X, kTargetlessRotationTolRad, kTargetlessTranslationTolM));
}

TEST_CASE("CpuBudget spaces runs by their CPU time over the share", "[daemon]") {
  using Clock = CpuBudget::Clock;
  const Clock::time_point t0 = Clock::now();
  CpuBudget budget(0.1);
  CHECK(budget.Allows(t0));
  budget.Spent(t0, 0.05);  // 50 ms of CPU at a tenth of a core: the next after 0.5 s
  CHECK_FALSE(budget.Allows(t0 + std::chrono::milliseconds(499)));
  CHECK(budget.Allows(t0 + std::chrono::milliseconds(500)));
  budget.Reset();
  CHECK(budget.Allows(t0));
  CpuBudget unlimited(1.0);
  unlimited.Spent(t0, 10.0);
  CHECK(unlimited.Allows(t0));
  // The thread's own CPU time moves with work done, not with sleep.
  const double before = CpuBudget::ThreadCpuSeconds();
  volatile double sink = 0.0;
  for (int k = 0; k < 20000000; ++k) sink = sink + 1e-9 * k;
  const double worked = CpuBudget::ThreadCpuSeconds() - before;
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const double slept = CpuBudget::ThreadCpuSeconds() - before - worked;
  CHECK(worked > 0.0);
  CHECK(slept < 0.05);
}

TEST_CASE("targetless: two seconds of dark frames start a second segment, named with its reason in "
          "status_t, and both segments calibrate together",
          "[daemon][targetless]") {
  const test::SynthLog& synth = test::ScenarioLog("ur5e_targetless");
  TempDir dir("handeyed_targetless_dark");
  int darkened = 0;
  int64_t t0 = -1;
  RewriteLog(synth.log, dir.Path("dark.lcm"), [&](io::LogEvent* e, io::LogWriter*) {
    if (t0 < 0) t0 = e->utime;
    const double t = 1e-6 * static_cast<double>(e->utime - t0);
    if (e->channel != "CAMERA" || t < 6.0 || t > 8.0) return true;
    const auto image = io::DecodeImage(e->data.data(), e->data.size());
    REQUIRE(image.ok());
    const vision::GrayImage black{image.value.width, image.value.height,
                                  std::vector<uint8_t>(static_cast<size_t>(image.value.width * image.value.height), 3)};
    e->data = io::EncodeImage(vision::Encode(black, vision::PixelFormat::kGray, image.value.utime));
    ++darkened;
    return true;
  });
  REQUIRE(darkened > 50);
  const ReplayRun r = Replay(synth.scenario, dir.Path("dark.lcm"), dir.Path("state"), dir.Path("out.lcm"));
  INFO(r.log_text);
  REQUIRE(!r.published.estimates.empty());
  CHECK(r.status.segments == 2);
  REQUIRE(r.status.segment_reasons.size() == 2);
  CHECK(r.status.segment_reasons[0] == "first keyframes");
  CHECK_THAT(r.status.segment_reasons[1], Catch::Contains("could not be posed"));
  CHECK(r.taker.tracking_lost > 50);
  CHECK(r.status.segments_used == 2);  // each with its own scale and reference frame
  CHECK(r.latest.calibration.solution.scales.size() == 2);
  // The status_t on the wire carries them too.
  CHECK(r.published.statuses.back().segment_reasons == r.status.segment_reasons);
  CHECK_THAT(r.published.estimates.back().X,
             test::IsometryNear(synth.X, kTargetlessRotationTolRad, kTargetlessTranslationTolM));
}

TEST_CASE("targetless refuses auto_restart and eye-to-hand, and mode target refuses a scene without a target",
          "[daemon][targetless]") {
  const test::SynthLog& synth = test::ScenarioLog("ur5e_targetless");
  TempDir dir("handeyed_targetless_config");
  io::LcmBus bus("memq://");
  std::ostringstream text;
  Log log(&text, Log::Level::kInfo);
  {
    const io::Scenario c = io::ReadScenarioFile(
        dir.Write("restart.yaml", Slurp(synth.scenario) + "daemon:\n  auto_restart: true\n"), io::ScenarioUse::kConfiguration);
    CHECK_THROWS_WITH(Daemon(c, &bus, dir.Path("s1"), &log), Catch::Contains("auto_restart"));
  }
  {
    const io::Scenario c = io::ReadScenarioFile(
        dir.Write("target.yaml", Slurp(synth.scenario) + "daemon:\n  mode: target\n"), io::ScenarioUse::kConfiguration);
    CHECK_THROWS_WITH(Daemon(c, &bus, dir.Path("s2"), &log), Catch::Contains("target mode needs"));
  }
  {
    std::string yaml = Slurp(synth.scenario);
    const size_t at = yaml.find("setup: eye-in-hand");
    REQUIRE(at != std::string::npos);
    yaml.replace(at, 18, "setup: eye-to-hand");
    const io::Scenario c = io::ReadScenarioFile(dir.Write("eth.yaml", yaml), io::ScenarioUse::kConfiguration);
    CHECK_THROWS_WITH(Daemon(c, &bus, dir.Path("s3"), &log), Catch::Contains("eye-in-hand only"));
  }
  CHECK_THROWS_WITH(io::ReadScenarioFile(dir.Write("bad.yaml", Slurp(synth.scenario) + "daemon:\n  mode: sfm\n"),
                                         io::ScenarioUse::kConfiguration),
                    Catch::Contains("daemon.mode"));
  CHECK_THROWS_WITH(io::ReadScenarioFile(dir.Write("points.yaml", Slurp(synth.scenario) +
                                                                      "daemon:\n  points_min: 400\n  points_max: 300\n"),
                                         io::ScenarioUse::kConfiguration),
                    Catch::Contains("points_min"));
}

}  // namespace
}  // namespace handeye::daemon
