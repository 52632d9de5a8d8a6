// The daemon's state file: the stations' camera covariance shapes survive a restart exactly,
// a damaged one is refused with the station named, and the file says whether its camera poses
// are metric.

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <string>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "handeye/core/lie.h"
#include "handeye/io/daemon_state.h"
#include "handeye/io/pose_file.h"

namespace handeye::io {
namespace {

using Catch::Matchers::Contains;

DaemonState TwoStations() {
  DaemonState state;
  for (int i = 0; i < 2; ++i) {
    core::Station s;
    s.utime = 1'000'000 * (i + 1);
    s.T_base_ee = core::MakeIsometry(Eigen::Vector3d(0.1 * i, 0.2, 0.3), Eigen::Vector3d(0.1, -0.2 * i, 0.3));
    s.T_cam_ref = core::MakeIsometry(Eigen::Vector3d(0.0, 0.1, 0.5), Eigen::Vector3d(0.2, 0.1, 0.1 * i));
    state.stations.push_back(s);
  }
  Eigen::Matrix<double, 6, 6> L = Eigen::Matrix<double, 6, 6>::Random();
  state.stations[1].camera_covariance = L * L.transpose() * 1e-7;  // the first has none
  return state;
}

TEST_CASE("camera covariance shapes survive the state file exactly, and a station without one "
          "stays without",
          "[daemon_state]") {
  const DaemonState state = TwoStations();
  const DaemonState back = ParseDaemonState(DaemonStateToJson(state), "state.json");
  REQUIRE(back.stations.size() == 2);
  CHECK(back.stations[0].camera_covariance.isZero(0.0));
  CHECK(back.stations[1].camera_covariance == state.stations[1].camera_covariance);
  CHECK(DaemonStateToJson(state).find("camera_covariance") != std::string::npos);
}

TEST_CASE("a camera covariance that is not finite or not symmetric is refused, naming the station",
          "[daemon_state]") {
  DaemonState state = TwoStations();
  SECTION("not symmetric") { state.stations[1].camera_covariance(0, 5) += 1.0; }
  SECTION("not finite") {
    state.stations[1].camera_covariance(2, 2) = std::numeric_limits<double>::quiet_NaN();
  }
  try {
    ParseDaemonState(DaemonStateToJson(state), "state.json");
    FAIL("accepted");
  } catch (const InputError& e) {
    CHECK_THAT(e.what(), Contains("state.json"));
    CHECK_THAT(e.what(), Contains("stations[1]: camera_covariance is not 36 finite numbers"));
  }
}

// The text of `state` rewritten by `edit` with its checksum made right again (FNV-1a 64 of the
// other members' compact text, as the format says), as another writer of the format would.
std::string Rewritten(const DaemonState& state, const std::function<void(nlohmann::ordered_json*)>& edit) {
  nlohmann::ordered_json j = nlohmann::ordered_json::parse(DaemonStateToJson(state));
  j.erase("checksum");
  edit(&j);
  uint64_t h = 14695981039346656037ULL;
  for (const unsigned char c : j.dump()) h = (h ^ c) * 1099511628211ULL;
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(h));
  j["checksum"] = hex;
  return j.dump(1);
}

TEST_CASE("the state says whether its camera poses are metric; a state that does not is refused",
          "[daemon_state]") {
  DaemonState state = TwoStations();
  CHECK(ParseDaemonState(DaemonStateToJson(state), "state.json").metric);
  state.metric = false;
  CHECK_FALSE(ParseDaemonState(DaemonStateToJson(state), "state.json").metric);
  CHECK(DaemonStateToJson(state).find("\"scale\": \"unknown\"") != std::string::npos);
  // Version 1 had no scale, and both modes wrote it: it cannot say which its poses are.
  const std::string v1 = Rewritten(state, [](nlohmann::ordered_json* j) {
    (*j)["version"] = 1;
    j->erase("scale");
  });
  CHECK_THROWS_WITH(ParseDaemonState(v1, "v1.json"), Contains("v1.json") && Contains("reads version 2"));
  // Without the scale, or with another word for it: refused, naming the file.
  const std::string none = Rewritten(state, [](nlohmann::ordered_json* j) { j->erase("scale"); });
  CHECK_THROWS_WITH(ParseDaemonState(none, "none.json"), Contains("none.json") && Contains("no scale"));
  const std::string other = Rewritten(state, [](nlohmann::ordered_json* j) { (*j)["scale"] = "metres"; });
  CHECK_THROWS_WITH(ParseDaemonState(other, "other.json"),
                    Contains("scale must be metric or unknown, got 'metres'"));
}

}  // namespace
}  // namespace handeye::io
