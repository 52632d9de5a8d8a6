#include "handeye/robot/pose_interpolation.h"

#include <cmath>
#include <stdexcept>

#include <catch2/catch.hpp>

#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::robot {
namespace {

using test::IsometryNear;

// Exp/Log and a few products lose a few ulps each; 1e-12 leaves two orders of margin.
constexpr double kExactRotTol = 1e-12;
constexpr double kExactTransTol = 1e-12;

Eigen::Vector3d RandomUnit(uint64_t* state) {
  Eigen::Vector3d v(core::StandardNormal(state), core::StandardNormal(state),
                    core::StandardNormal(state));
  return v.normalized();
}

// A constant twist: angular velocity omega (rad/s) about a fixed axis through a constant
// initial orientation, and a constant linear velocity (m/s).
struct ConstantTwist {
  Eigen::Matrix3d R_start;
  Eigen::Vector3d axis;
  double omega;
  Eigen::Vector3d p_start;
  Eigen::Vector3d v;
  Eigen::Isometry3d At(double t_s) const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = R_start * core::ExpSO3(omega * t_s * axis);
    T.translation() = p_start + t_s * v;
    return T;
  }
};

ConstantTwist RandomTwist(uint64_t* state) {
  ConstantTwist m;
  m.R_start = core::ExpSO3(2.0 * RandomUnit(state));
  m.axis = RandomUnit(state);
  m.omega = 0.2 + 2.0 * core::Uniform01(state);  // below pi rad per second
  m.p_start = Eigen::Vector3d(core::StandardNormal(state), core::StandardNormal(state),
                              core::StandardNormal(state));
  m.v = 0.5 * RandomUnit(state);
  return m;
}

RobotSample Robot(int64_t utime, const Eigen::Isometry3d& T) { return {utime, T}; }
CameraSample Camera(int64_t utime) {
  return {utime, core::MakeIsometry({0.1, 0.2, 0.3}, {1, 2, 3})};
}

TEST_CASE("InterpolatePose is exact for a constant twist", "[interpolation]") {
  const int seed = GENERATE(range(0, 20));
  uint64_t state = static_cast<uint64_t>(seed) + 1000;
  const ConstantTwist motion = RandomTwist(&state);
  const double t0 = core::Uniform01(&state);
  const double t1 = t0 + 1.0;
  for (double alpha : {0.0, 0.1, 0.25, 0.5, 0.8, 1.0}) {
    INFO("alpha " << alpha);
    CHECK_THAT(InterpolatePose(motion.At(t0), motion.At(t1), alpha),
               IsometryNear(motion.At(t0 + alpha * (t1 - t0)), kExactRotTol, kExactTransTol));
  }
}

TEST_CASE("InterpolatePose returns the endpoints at alpha 0 and 1", "[interpolation]") {
  uint64_t state = 5;
  const Eigen::Isometry3d T0 = core::RandomProtocolPose(&state, 0.1, 3.0, 0.1, 2.0);
  const Eigen::Isometry3d T1 = core::RandomProtocolPose(&state, 0.1, 3.0, 0.1, 2.0);
  CHECK_THAT(InterpolatePose(T0, T1, 0.0), IsometryNear(T0, kExactRotTol, kExactTransTol));
  CHECK_THAT(InterpolatePose(T0, T1, 1.0), IsometryNear(T1, kExactRotTol, kExactTransTol));
  CHECK_THAT(InterpolatePose(T0, T0, 0.37), IsometryNear(T0, kExactRotTol, kExactTransTol));
}

TEST_CASE("InterpolatePose takes the shortest path across a quaternion sign flip",
          "[interpolation]") {
  // 170 degrees and -170 degrees about z are 20 degrees apart; the midpoint is 180 degrees,
  // not 0. The end quaternion is stored with the opposite sign of the nearer one.
  const double a = 170.0 * M_PI / 180.0;
  const Eigen::Quaterniond q0(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()));
  Eigen::Quaterniond q1(Eigen::AngleAxisd(-a, Eigen::Vector3d::UnitZ()));
  REQUIRE(q0.dot(q1) < 0.0);
  Eigen::Isometry3d T0 = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T1 = Eigen::Isometry3d::Identity();
  T0.linear() = q0.toRotationMatrix();
  T1.linear() = q1.toRotationMatrix();
  T1.translation() = Eigen::Vector3d(2.0, -4.0, 6.0);

  Eigen::Isometry3d expected = Eigen::Isometry3d::Identity();
  expected.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  expected.translation() = Eigen::Vector3d(1.0, -2.0, 3.0);
  CHECK_THAT(InterpolatePose(T0, T1, 0.5), IsometryNear(expected, kExactRotTol, kExactTransTol));

  // A quarter of the way: 175 degrees, i.e. still on the short arc.
  expected.linear() =
      Eigen::AngleAxisd(175.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  expected.translation() = Eigen::Vector3d(0.5, -1.0, 1.5);
  CHECK_THAT(InterpolatePose(T0, T1, 0.25), IsometryNear(expected, kExactRotTol, kExactTransTol));

  // Flipping the sign of the stored quaternion does not change the rotation or the path.
  q1.coeffs() = -q1.coeffs();
  T1.linear() = q1.toRotationMatrix();
  CHECK_THAT(InterpolatePose(T0, T1, 0.25), IsometryNear(expected, kExactRotTol, kExactTransTol));
}

TEST_CASE("AssociateByTime interpolates the robot pose at each camera stamp",
          "[association]") {
  const int seed = GENERATE(range(0, 10));
  uint64_t state = static_cast<uint64_t>(seed) + 2000;
  const ConstantTwist motion = RandomTwist(&state);
  std::vector<RobotSample> robot;
  for (int64_t utime = 0; utime <= 1'000'000; utime += 10'000) {
    robot.push_back(Robot(utime, motion.At(1e-6 * static_cast<double>(utime))));
  }
  AssociationOptions options;
  options.time_offset_us = 1'234;
  options.max_dt_us = 10'000;
  std::vector<CameraSample> camera;
  for (int64_t utime = 3'000; utime < 990'000; utime += 33'333) camera.push_back(Camera(utime));

  const AssociationResult result = AssociateByTime(robot, camera, options);
  REQUIRE(result.stations.size() == camera.size());
  CHECK(result.dropped() == 0);
  for (size_t k = 0; k < camera.size(); ++k) {
    const core::Station& s = result.stations[k];
    CHECK(s.utime == camera[k].utime + options.time_offset_us);
    CHECK(s.segment == 0);
    CHECK(s.T_cam_ref.isApprox(camera[k].T_cam_ref));
    CHECK_THAT(s.T_base_ee, IsometryNear(motion.At(1e-6 * static_cast<double>(s.utime)),
                                         kExactRotTol, kExactTransTol));
  }
}

TEST_CASE("AssociateByTime uses a robot sample with exactly the camera stamp", "[association]") {
  // A non-uniform motion: interpolating between neighbours would not give the middle pose.
  const Eigen::Isometry3d T_a = core::MakeIsometry({0.0, 0.0, 0.0}, {0.0, 0.0, 0.0});
  const Eigen::Isometry3d T_b = core::MakeIsometry({0.3, -0.2, 0.1}, {5.0, 0.0, 0.0});
  const Eigen::Isometry3d T_c = core::MakeIsometry({0.0, 0.0, 0.0}, {0.0, 0.0, 1.0});
  const std::vector<RobotSample> robot = {Robot(100, T_a), Robot(200, T_b), Robot(300, T_c)};
  AssociationOptions options;
  options.time_offset_us = -50;
  options.max_dt_us = 1'000;

  const AssociationResult result =
      AssociateByTime(robot, {Camera(250), Camera(150), Camera(350)}, options);
  REQUIRE(result.stations.size() == 3);
  CHECK(result.dropped() == 0);
  CHECK(result.stations[0].utime == 200);
  CHECK(result.stations[0].T_base_ee.isApprox(T_b, 0.0));
  // The first and last robot samples are matched exactly too (no neighbour on one side).
  CHECK(result.stations[1].utime == 100);
  CHECK(result.stations[1].T_base_ee.isApprox(T_a, 0.0));
  CHECK(result.stations[2].utime == 300);
  CHECK(result.stations[2].T_base_ee.isApprox(T_c, 0.0));
}

TEST_CASE("AssociateByTime drops camera samples before the first robot sample",
          "[association]") {
  const std::vector<RobotSample> robot = {Robot(1'000, Eigen::Isometry3d::Identity()),
                                          Robot(2'000, Eigen::Isometry3d::Identity())};
  AssociationOptions options;
  options.max_dt_us = 10'000;
  // 1'000 - 1 with the offset: one microsecond too early.
  options.time_offset_us = 500;
  const AssociationResult result = AssociateByTime(robot, {Camera(499), Camera(-5'000)}, options);
  CHECK(result.stations.empty());
  CHECK(result.dropped_before_first == 2);
  CHECK(result.dropped_after_last == 0);
  CHECK(result.dropped_gap == 0);
  CHECK(result.dropped() == 2);
}

TEST_CASE("AssociateByTime drops camera samples after the last robot sample", "[association]") {
  const std::vector<RobotSample> robot = {Robot(1'000, Eigen::Isometry3d::Identity()),
                                          Robot(2'000, Eigen::Isometry3d::Identity())};
  AssociationOptions options;
  options.max_dt_us = 10'000;
  options.time_offset_us = -500;
  const AssociationResult result = AssociateByTime(robot, {Camera(2'501), Camera(1'600)}, options);
  REQUIRE(result.stations.size() == 1);
  CHECK(result.stations[0].utime == 1'100);
  CHECK(result.dropped_before_first == 0);
  CHECK(result.dropped_after_last == 1);
  CHECK(result.dropped_gap == 0);
}

TEST_CASE("AssociateByTime drops camera samples in a robot gap longer than max_dt",
          "[association]") {
  const Eigen::Isometry3d T0 = core::MakeIsometry({0.0, 0.0, 0.0}, {0.0, 0.0, 0.0});
  const Eigen::Isometry3d T1 = core::MakeIsometry({0.0, 0.0, 1.0}, {1.0, 0.0, 0.0});
  const std::vector<RobotSample> robot = {Robot(0, T0), Robot(100, T0), Robot(300, T1)};
  AssociationOptions options;
  options.max_dt_us = 100;
  // 150: 50 after 100 but 150 before 300. 290: 190 after 100. 200: exactly 100 from both,
  // which is within the limit.
  const AssociationResult result =
      AssociateByTime(robot, {Camera(150), Camera(290), Camera(200), Camera(50)}, options);
  CHECK(result.dropped_gap == 2);
  CHECK(result.dropped_before_first == 0);
  CHECK(result.dropped_after_last == 0);
  REQUIRE(result.stations.size() == 2);
  CHECK(result.stations[0].utime == 200);
  CHECK_THAT(result.stations[0].T_base_ee,
             IsometryNear(InterpolatePose(T0, T1, 0.5), kExactRotTol, kExactTransTol));
  CHECK(result.stations[1].utime == 50);
  CHECK_THAT(result.stations[1].T_base_ee, IsometryNear(T0, kExactRotTol, kExactTransTol));
}

TEST_CASE("AssociateByTime with no robot samples drops everything as before-first",
          "[association]") {
  const AssociationResult result = AssociateByTime({}, {Camera(1), Camera(2)}, {});
  CHECK(result.stations.empty());
  CHECK(result.dropped_before_first == 2);
  CHECK(result.dropped() == 2);
}

TEST_CASE("AssociationOptions::Validate rejects a negative max_dt_us", "[association]") {
  AssociationOptions options;
  CHECK_NOTHROW(options.Validate());
  options.max_dt_us = -1;
  CHECK_THROWS_WITH(options.Validate(), Catch::Contains("max_dt_us") && Catch::Contains("-1"));
}

}  // namespace
}  // namespace handeye::robot
