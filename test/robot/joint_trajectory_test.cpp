#include "handeye/robot/joint_trajectory.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::robot {
namespace {

using Catch::Contains;
using test::IsMatrixNear;

// Polynomial evaluations of joint values ~1 rad: a few ulps.
constexpr double kExactTol = 1e-12;
// Central differences with step 1e-6 s on trajectories whose third derivative is below ~100
// rad/s^3: truncation ~1e-10, rounding ~1e-10.
constexpr double kDiffStep = 1e-6;
constexpr double kDiffTol = 1e-7;

Eigen::VectorXd V(double a, double b) { return Eigen::Vector2d(a, b); }
const Eigen::VectorXd kZero = Eigen::VectorXd::Zero(2);

std::vector<JointWaypoint> Waypoints() {
  // Arrivals at 0, 2.5 (0.5 s dwell + 2 s move) and 4.0 (no dwell + 1.5 s move); 1 s final dwell.
  return {{V(0.0, 1.0), 99.0, 0.5}, {V(1.0, -0.5), 2.0, 0.0}, {V(-0.5, 0.25), 1.5, 1.0}};
}

Eigen::VectorXd NumericVelocity(const JointTrajectory& trajectory, double t) {
  return (trajectory.Position(t + kDiffStep) - trajectory.Position(t - kDiffStep)) /
         (2 * kDiffStep);
}

TEST_CASE("Quintic trajectory passes the waypoints at the right times", "[trajectory]") {
  const std::vector<JointWaypoint> waypoints = Waypoints();
  const JointTrajectory trajectory(waypoints, TrajectoryProfile::kQuintic);
  CHECK(trajectory.DurationS() == Approx(5.0));
  const double arrivals[] = {0.0, 2.5, 4.0};
  for (int i = 0; i < 3; ++i) {
    INFO("waypoint " << i);
    CHECK(trajectory.ArrivalS(i) == Approx(arrivals[i]));
    CHECK_THAT(trajectory.Position(arrivals[i]), IsMatrixNear(waypoints[i].q, kExactTol));
    CHECK_THAT(trajectory.Velocity(arrivals[i]), IsMatrixNear(kZero, 0.0));
  }
  // Halfway through a move, s(1/2) = 1/2; velocity peaks at 15/8 (q1 - q0) / move_s.
  CHECK_THAT(trajectory.Position(1.5),
             IsMatrixNear(Eigen::VectorXd(0.5 * (waypoints[0].q + waypoints[1].q)), kExactTol));
  CHECK_THAT(trajectory.Velocity(1.5),
             IsMatrixNear(Eigen::VectorXd(15.0 / 8.0 * (waypoints[1].q - waypoints[0].q) / 2.0),
                          kExactTol));
  // Clamped outside [0, duration].
  CHECK_THAT(trajectory.Position(-3.0), IsMatrixNear(waypoints[0].q, 0.0));
  CHECK_THAT(trajectory.Position(7.0), IsMatrixNear(waypoints[2].q, 0.0));
  CHECK_THAT(trajectory.Velocity(7.0), IsMatrixNear(kZero, 0.0));
}

TEST_CASE("Quintic trajectory holds still during dwells and starts and stops smoothly",
          "[trajectory]") {
  const std::vector<JointWaypoint> waypoints = Waypoints();
  const JointTrajectory trajectory(waypoints, TrajectoryProfile::kQuintic);
  for (double t : {0.0, 0.2, 0.5, 4.0, 4.3, 4.99, 5.0}) {
    INFO("t " << t);
    const Eigen::VectorXd& q = t < 1.0 ? waypoints[0].q : waypoints[2].q;
    CHECK_THAT(trajectory.Position(t), IsMatrixNear(q, 0.0));
    CHECK_THAT(trajectory.Velocity(t), IsMatrixNear(kZero, 0.0));
  }
  // Zero acceleration at each end of a move: velocity is O(tau^2) there.
  CHECK(trajectory.Velocity(0.5 + 1e-4).norm() < 1e-6);
  CHECK(trajectory.Velocity(2.5 - 1e-4).norm() < 1e-6);
  const auto rest = trajectory.RestIntervals();
  REQUIRE(rest.size() == 2);
  CHECK(rest[0].first == Approx(0.0));
  CHECK(rest[0].second == Approx(0.5));
  CHECK(rest[1].first == Approx(4.0));
  CHECK(rest[1].second == Approx(5.0));
}

TEST_CASE("Trajectory velocity equals central differences of position", "[trajectory]") {
  const int seed = GENERATE(range(0, 10));
  uint64_t state = 500 + static_cast<uint64_t>(seed);
  for (const TrajectoryProfile profile :
       {TrajectoryProfile::kQuintic, TrajectoryProfile::kContinuous}) {
    const JointTrajectory trajectory(Waypoints(), profile);
    const double t = kDiffStep + (trajectory.DurationS() - 2 * kDiffStep) * core::Uniform01(&state);
    INFO("t " << t);
    CHECK_THAT(trajectory.Velocity(t), IsMatrixNear(NumericVelocity(trajectory, t), kDiffTol));
  }
}

TEST_CASE("Continuous trajectory passes the waypoints without stopping, C1 and C2",
          "[trajectory]") {
  std::vector<JointWaypoint> waypoints = Waypoints();
  waypoints.push_back({V(0.75, 0.0), 1.0, 0.0});
  const JointTrajectory trajectory(waypoints, TrajectoryProfile::kContinuous);
  // Knots at the cumulative move times, dwells ignored: 0, 2, 3.5, 4.5.
  const double knots[] = {0.0, 2.0, 3.5, 4.5};
  CHECK(trajectory.DurationS() == Approx(4.5));
  CHECK(trajectory.RestIntervals().empty());
  for (int i = 0; i < 4; ++i) {
    INFO("waypoint " << i);
    CHECK(trajectory.ArrivalS(i) == Approx(knots[i]));
    CHECK_THAT(trajectory.Position(knots[i]), IsMatrixNear(waypoints[i].q, kExactTol));
  }
  CHECK_THAT(trajectory.Velocity(0.0), IsMatrixNear(kZero, kExactTol));
  CHECK_THAT(trajectory.Velocity(4.5), IsMatrixNear(kZero, kExactTol));
  // Interior knots: moving, with the velocity and acceleration equal from both sides. The
  // one-sided values are 1e-9 s off the knot: they differ from the knot's by acc * 1e-9
  // (velocity) and jerk * 1e-9 (acceleration), jerk below ~10 here.
  constexpr double kSide = 1e-9;
  constexpr double kSideTol = 1e-7;
  // One-sided differences over 1e-4 s: each is the knot acceleration within jerk * 1e-4.
  constexpr double kAccelTol = 1e-2;
  const auto acceleration = [&](double t, double sign) -> Eigen::VectorXd {
    return sign * (trajectory.Velocity(t + sign * 1e-4) - trajectory.Velocity(t)) / 1e-4;
  };
  for (int i = 1; i <= 2; ++i) {
    INFO("knot " << i);
    const double t = knots[i];
    CHECK(trajectory.Velocity(t).norm() > 0.1);
    CHECK_THAT(trajectory.Velocity(t - kSide), IsMatrixNear(trajectory.Velocity(t + kSide), kSideTol));
    CHECK_THAT(acceleration(t - kSide, -1.0), IsMatrixNear(acceleration(t + kSide, 1.0), kAccelTol));
  }
}

TEST_CASE("A single waypoint is a trajectory that stays put", "[trajectory]") {
  const JointTrajectory quintic({{V(0.3, 0.4), 1.0, 2.0}}, TrajectoryProfile::kQuintic);
  CHECK(quintic.DurationS() == Approx(2.0));
  CHECK_THAT(quintic.Position(1.0), IsMatrixNear(V(0.3, 0.4), 0.0));
  CHECK(quintic.RestIntervals() == std::vector<std::pair<double, double>>{{0.0, 2.0}});
  const JointTrajectory continuous({{V(0.3, 0.4), 1.0, 2.0}}, TrajectoryProfile::kContinuous);
  CHECK(continuous.DurationS() == 0.0);
  CHECK_THAT(continuous.Velocity(0.0), IsMatrixNear(kZero, 0.0));
}

TEST_CASE("Invalid waypoints are refused with the index and field", "[trajectory]") {
  const auto make = [](std::vector<JointWaypoint> w) {
    return JointTrajectory(std::move(w), TrajectoryProfile::kQuintic);
  };
  CHECK_THROWS_AS(make({}), std::invalid_argument);
  CHECK_THROWS_WITH(make({}), Contains("no waypoints"));
  std::vector<JointWaypoint> w = Waypoints();
  w[2].q = Eigen::Vector3d(0, 0, 0);
  CHECK_THROWS_WITH(make(w), Contains("waypoints[2].q has 3 joints"));
  w = Waypoints();
  w[1].move_s = 0.0;
  CHECK_THROWS_WITH(make(w), Contains("waypoints[1].move_s"));
  w = Waypoints();
  w[0].move_s = 0.0;  // ignored for the first waypoint
  CHECK_NOTHROW(make(w));
  w = Waypoints();
  w[2].q[1] = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(make(w), Contains("waypoints[2].q is not finite"));
  w = Waypoints();
  w[1].dwell_s = -1.0;
  CHECK_THROWS_WITH(make(w), Contains("waypoints[1].dwell_s"));
  w = Waypoints();
  w[0].q.resize(0);
  CHECK_THROWS_WITH(make(w), Contains("waypoints[0].q is empty"));
}

}  // namespace
}  // namespace handeye::robot
