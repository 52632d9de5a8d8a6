// The daemon's state file: the stations' camera covariance shapes survive a restart exactly,
// and a damaged one is refused with the station named.

#include <cmath>
#include <limits>
#include <string>

#include <catch2/catch.hpp>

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

}  // namespace
}  // namespace handeye::io
