#include "handeye/pipeline/station_taker.h"

#include <memory>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/io/lcm_log.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/io/scenario_file.h"
#include "daemon/synth_fixture.h"

namespace handeye::pipeline {
namespace {

// Feeds the synthetic log to a StationTaker built from its scenario.
struct Fed {
  std::vector<core::Station> stations;
  StationTakerCounters counters;
};

Fed Feed(const StationPolicy& policy, bool joints = true) {
  const test::SynthLog& synth = test::ShortChessboardLog();
  const io::Scenario config = io::ReadScenarioFile(synth.scenario, io::ScenarioUse::kConfiguration);
  StationTaker taker(io::BuildChain(config.robot),
                     std::make_unique<ChessboardFrontEnd>(config.scene.chessboards.front().target,
                                                          config.camera.model, 2.0),
                     policy);
  io::LogReader reader(synth.log);
  std::vector<uint8_t> data;
  Fed fed;
  for (size_t i = 0; i < reader.size(); ++i) {
    reader.ReadData(i, &data);
    if (reader.Info(i).channel == config.joint_states.channel && joints) {
      const auto js = io::DecodeJointState(data.data(), data.size());
      REQUIRE(js.ok());
      taker.AddJointState(js.value);
    } else if (reader.Info(i).channel == config.camera.channel) {
      const auto image = io::DecodeImage(data.data(), data.size());
      REQUIRE(image.ok());
      taker.AddImage(image.value);
    }
    taker.Process(&fed.stations);
  }
  fed.counters = taker.counters();
  return fed;
}

TEST_CASE("one station per still period, with the target found, the front end run only there",
          "[pipeline]") {
  const Fed fed = Feed(StationPolicy{});
  // Home and the 10 stations of the routine.
  CHECK(fed.stations.size() == 11);
  CHECK(fed.counters.stations == 11);
  CHECK(fed.counters.target_not_found == 0);
  CHECK(fed.counters.detections == 11);  // no detection on frames that cannot become stations
  CHECK(fed.counters.frames_dropped == 0);
  for (size_t i = 1; i < fed.stations.size(); ++i) CHECK(fed.stations[i].utime > fed.stations[i - 1].utime);
}

TEST_CASE("a still period too close to the previous station gives no station", "[pipeline]") {
  StationPolicy policy;
  policy.min_rotation_deg = 170.0;
  policy.min_translation_m = 10.0;
  const Fed fed = Feed(policy);
  CHECK(fed.stations.size() == 1);  // the first is always taken
  CHECK(fed.counters.too_close == 10);
}

TEST_CASE("frames waiting for joint states that never come are dropped oldest first and counted",
          "[pipeline]") {
  StationPolicy policy;
  policy.max_pending_frames = 8;
  const Fed fed = Feed(policy, /*joints=*/false);
  CHECK(fed.stations.empty());
  CHECK(fed.counters.frames_dropped == fed.counters.frames - 8);
}

TEST_CASE("a station policy with an invalid field is refused naming it", "[pipeline]") {
  StationPolicy p;
  p.still_window_us = 0;
  CHECK_THROWS_WITH(p.Validate(), Catch::Contains("still_window_us"));
  p = StationPolicy{};
  p.min_rotation_deg = -1.0;
  CHECK_THROWS_WITH(p.Validate(), Catch::Contains("min_rotation_deg"));
}

}  // namespace
}  // namespace handeye::pipeline
