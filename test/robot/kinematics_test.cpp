#include "handeye/robot/kinematics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"
#include "support/temp_dir.h"

namespace handeye::robot {
namespace {

using Catch::Contains;
using test::IsMatrixNear;
using test::IsometryNear;

// A chain of 6-7 products of 4x4 transforms with entries below ~1 m loses a few ulps per
// product; 1e-12 leaves three orders of margin and is far below any physical tolerance.
constexpr double kFkRotTol = 1e-12;
constexpr double kFkTransTol = 1e-12;
// Central differences with step 1e-6: truncation ~h^2 (1e-12) and rounding ~eps / h (1e-10).
constexpr double kDiffStep = 1e-6;
constexpr double kJacobianTol = 1e-8;
// IK: the brief asks for pose errors below 1e-9 (the solver's own tolerances are 1e-10).
constexpr double kIkTol = 1e-9;

const std::string kPandaUrdf = std::string(HANDEYE_SOURCE_DIR) + "/config/robots/panda.urdf";

Eigen::Isometry3d Pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = t;
  return T;
}
Eigen::Matrix3d Rot(double angle, const Eigen::Vector3d& axis) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}
const Eigen::Vector3d kX = Eigen::Vector3d::UnitX();
const Eigen::Vector3d kY = Eigen::Vector3d::UnitY();
const Eigen::Vector3d kZ = Eigen::Vector3d::UnitZ();

DhJoint Row(const std::string& name, double a, double alpha, double d, double lower = -2 * M_PI,
            double upper = 2 * M_PI) {
  DhJoint joint;
  joint.name = name;
  joint.a_m = a;
  joint.alpha_rad = alpha;
  joint.d_m = d;
  joint.lower = lower;
  joint.upper = upper;
  return joint;
}

// Universal Robots UR5e, standard DH as published by Universal Robots.
constexpr double kUrD1 = 0.1625, kUrA2 = -0.425, kUrA3 = -0.3922, kUrD4 = 0.1333,
                 kUrD5 = 0.0997, kUrD6 = 0.0996;
DhTable Ur5eStandard() {
  DhTable table;
  table.convention = DhConvention::kStandard;
  table.joints = {Row("shoulder_pan", 0, M_PI / 2, kUrD1), Row("shoulder_lift", kUrA2, 0, 0),
                  Row("elbow", kUrA3, 0, 0),           Row("wrist_1", 0, M_PI / 2, kUrD4),
                  Row("wrist_2", 0, -M_PI / 2, kUrD5), Row("wrist_3", 0, 0, kUrD6)};
  return table;
}
// The same arm in modified DH: row i takes the a and alpha of standard row i-1.
DhTable Ur5eModified() {
  DhTable table;
  table.convention = DhConvention::kModified;
  table.joints = {Row("shoulder_pan", 0, 0, kUrD1),      Row("shoulder_lift", 0, M_PI / 2, 0),
                  Row("elbow", kUrA2, 0, 0),             Row("wrist_1", kUrA3, 0, kUrD4),
                  Row("wrist_2", 0, M_PI / 2, kUrD5),    Row("wrist_3", 0, -M_PI / 2, kUrD6)};
  return table;
}

// Franka Emika Panda, modified DH as published by Franka, flange Tz(0.107), datasheet limits.
DhTable PandaModified() {
  DhTable table;
  table.convention = DhConvention::kModified;
  table.joints = {Row("panda_joint1", 0, 0, 0.333, -2.8973, 2.8973),
                  Row("panda_joint2", 0, -M_PI / 2, 0, -1.7628, 1.7628),
                  Row("panda_joint3", 0, M_PI / 2, 0.316, -2.8973, 2.8973),
                  Row("panda_joint4", 0.0825, M_PI / 2, 0, -3.0718, -0.0698),
                  Row("panda_joint5", -0.0825, -M_PI / 2, 0.384, -2.8973, 2.8973),
                  Row("panda_joint6", 0, M_PI / 2, 0, -0.0175, 3.7525),
                  Row("panda_joint7", 0.088, M_PI / 2, 0, -2.8973, 2.8973)};
  table.T_last_flange.translation() = Eigen::Vector3d(0, 0, 0.107);
  return table;
}
// The same arm in standard DH: row i takes the a and alpha of modified row i+1.
DhTable PandaStandard() {
  DhTable table = PandaModified();
  table.convention = DhConvention::kStandard;
  for (size_t i = 0; i < table.joints.size(); ++i) {
    const bool last = i + 1 == table.joints.size();
    table.joints[i].a_m = last ? 0.0 : PandaModified().joints[i + 1].a_m;
    table.joints[i].alpha_rad = last ? 0.0 : PandaModified().joints[i + 1].alpha_rad;
  }
  return table;
}

// Product of exponentials (Brockett), written from the arm's geometry at q = 0 and nothing of
// the DH code: T(q) = prod_i exp([S_i] q_i) M with revolute screws S_i = (w_i, -w_i x r_i),
// w_i the unit axis and r_i a point on it, both in base at q = 0; M the flange pose at q = 0.
struct Screw {
  Eigen::Vector3d w;
  Eigen::Vector3d r;
};
Eigen::Isometry3d PoeForward(const std::vector<Screw>& screws, const Eigen::Isometry3d& M,
                             const Eigen::VectorXd& q) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (size_t i = 0; i < screws.size(); ++i) {
    // A rotation by q about the line through r: p -> R (p - r) + r.
    const Eigen::Matrix3d R = core::ExpSO3(q[static_cast<Eigen::Index>(i)] * screws[i].w);
    T = T * Pose(R, screws[i].r - R * screws[i].r);
  }
  return T * M;
}

// UR5e at q = 0 (all links along base x, wrist offsets along -y and -z): axes z; -y through
// the shoulder (0, 0, d1); -y at the elbow (a2, 0, d1); -y at wrist 1 (a2 + a3, 0, d1); -z at
// wrist 2 (a2 + a3, -d4, d1); -y at wrist 3 (a2 + a3, -d4, d1 - d5). Flange at
// (a2 + a3, -(d4 + d6), d1 - d5), its z along base -y: Rx(pi/2).
std::vector<Screw> Ur5eScrews() {
  return {{kZ, Eigen::Vector3d::Zero()},
          {-kY, Eigen::Vector3d(0, 0, kUrD1)},
          {-kY, Eigen::Vector3d(kUrA2, 0, kUrD1)},
          {-kY, Eigen::Vector3d(kUrA2 + kUrA3, 0, kUrD1)},
          {-kZ, Eigen::Vector3d(kUrA2 + kUrA3, -kUrD4, kUrD1)},
          {-kY, Eigen::Vector3d(kUrA2 + kUrA3, -kUrD4, kUrD1 - kUrD5)}};
}
const Eigen::Isometry3d kUr5eZero =
    Pose(Rot(M_PI / 2, kX), Eigen::Vector3d(kUrA2 + kUrA3, -(kUrD4 + kUrD6), kUrD1 - kUrD5));

// Panda at q = 0 (arm straight up, 0.0825 m elbow offset along x, 0.088 m flange offset along
// x): axes z at height 0.333; y (-y seen from link 2) ... taken from the frames: z through
// (0,0,0.333); +y through (0,0,0.333); z through (0,0,0.649); -y through (0.0825,0,0.649); z
// through (0,0,1.033); -y through (0,0,1.033); -z through (0.088,0,1.033). Flange 0.107 m below
// joint 7: (0.088, 0, 0.926), rotated pi about x (pointing down).
std::vector<Screw> PandaScrews() {
  return {{kZ, Eigen::Vector3d(0, 0, 0.333)},      {kY, Eigen::Vector3d(0, 0, 0.333)},
          {kZ, Eigen::Vector3d(0, 0, 0.649)},      {-kY, Eigen::Vector3d(0.0825, 0, 0.649)},
          {kZ, Eigen::Vector3d(0, 0, 1.033)},      {-kY, Eigen::Vector3d(0, 0, 1.033)},
          {-kZ, Eigen::Vector3d(0.088, 0, 1.033)}};
}
const Eigen::Isometry3d kPandaZero = Pose(Rot(M_PI, kX), Eigen::Vector3d(0.088, 0, 0.926));

// Joints uniform within the chain's limits.
Eigen::VectorXd RandomQ(const SerialChain& chain, uint64_t* state) {
  Eigen::VectorXd q(chain.JointCount());
  for (int i = 0; i < chain.JointCount(); ++i) {
    const double lo = chain.LowerLimits()[i], hi = chain.UpperLimits()[i];
    q[i] = lo + (hi - lo) * core::Uniform01(state);
  }
  return q;
}

Eigen::VectorXd Q(std::initializer_list<double> values) {
  Eigen::VectorXd q(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (double v : values) q[i++] = v;
  return q;
}

TEST_CASE("UR5e forward kinematics at hand-derived configurations", "[kinematics][fk]") {
  const SerialChain ur5e = SerialChain::FromDh(Ur5eStandard());
  CHECK_THAT(ur5e.Forward(Eigen::VectorXd::Zero(6)), IsometryNear(kUr5eZero, kFkRotTol, kFkTransTol));
  // Shoulder pan by pi/2 turns the whole zero pose about base z.
  CHECK_THAT(ur5e.Forward(Q({M_PI / 2, 0, 0, 0, 0, 0})),
             IsometryNear(Pose(Rot(M_PI / 2, kZ), Eigen::Vector3d::Zero()) * kUr5eZero,
                          kFkRotTol, kFkTransTol));
  // Shoulder lift -pi/2 (about -y, i.e. +pi/2 about y) raises the arm straight up:
  // flange at (-d5, -(d4 + d6), d1 - a2 - a3), orientation Ry(pi/2) Rx(pi/2).
  CHECK_THAT(ur5e.Forward(Q({0, -M_PI / 2, 0, 0, 0, 0})),
             IsometryNear(Pose(Rot(M_PI / 2, kY) * Rot(M_PI / 2, kX),
                               Eigen::Vector3d(-kUrD5, -(kUrD4 + kUrD6), kUrD1 - kUrA2 - kUrA3)),
                          kFkRotTol, kFkTransTol));
}

TEST_CASE("Panda forward kinematics at hand-derived configurations", "[kinematics][fk]") {
  const SerialChain panda = SerialChain::FromDh(PandaModified());
  CHECK_THAT(panda.Forward(Eigen::VectorXd::Zero(7)),
             IsometryNear(kPandaZero, kFkRotTol, kFkTransTol));
  CHECK_THAT(panda.Forward(Q({M_PI / 2, 0, 0, 0, 0, 0, 0})),
             IsometryNear(Pose(Rot(M_PI / 2, kZ) * Rot(M_PI, kX), Eigen::Vector3d(0, 0.088, 0.926)),
                          kFkRotTol, kFkTransTol));
  // Elbow (joint 4, axis -y through (0.0825, 0, 0.649)) at -pi/2 = +pi/2 about y folds the
  // forearm forward: the flange offset (0.0055, 0, 0.277) from the elbow becomes
  // (0.277, 0, -0.0055).
  CHECK_THAT(panda.Forward(Q({0, 0, 0, -M_PI / 2, 0, 0, 0})),
             IsometryNear(Pose(Rot(M_PI / 2, kY) * Rot(M_PI, kX),
                               Eigen::Vector3d(0.0825 + 0.277, 0, 0.649 - 0.0055)),
                          kFkRotTol, kFkTransTol));
}

TEST_CASE("DH forward kinematics equals an independent product of exponentials",
          "[kinematics][fk]") {
  const int seed = GENERATE(range(0, 20));
  uint64_t state = 7000 + static_cast<uint64_t>(seed);
  const SerialChain ur5e = SerialChain::FromDh(Ur5eStandard());
  const SerialChain panda = SerialChain::FromDh(PandaModified());
  const Eigen::VectorXd q_ur = RandomQ(ur5e, &state);
  const Eigen::VectorXd q_panda = RandomQ(panda, &state);
  CHECK_THAT(ur5e.Forward(q_ur),
             IsometryNear(PoeForward(Ur5eScrews(), kUr5eZero, q_ur), kFkRotTol, kFkTransTol));
  CHECK_THAT(panda.Forward(q_panda), IsometryNear(PoeForward(PandaScrews(), kPandaZero, q_panda),
                                                  kFkRotTol, kFkTransTol));
}

TEST_CASE("Panda DH table and config/robots/panda.urdf agree", "[kinematics][urdf]") {
  const SerialChain dh = SerialChain::FromDh(PandaModified());
  const SerialChain urdf = SerialChain::FromUrdfFile(kPandaUrdf, "panda_link0", "panda_link8");
  REQUIRE(urdf.JointCount() == 7);
  CHECK(urdf.JointNames() == dh.JointNames());
  CHECK_THAT(urdf.LowerLimits(), IsMatrixNear(dh.LowerLimits(), 0.0));
  CHECK_THAT(urdf.UpperLimits(), IsMatrixNear(dh.UpperLimits(), 0.0));
  uint64_t state = 42;
  for (int k = 0; k < 50; ++k) {
    const Eigen::VectorXd q = RandomQ(dh, &state);
    INFO("sample " << k << " q " << q.transpose());
    CHECK_THAT(urdf.Forward(q), IsometryNear(dh.Forward(q), kFkRotTol, kFkTransTol));
  }
}

TEST_CASE("Standard and modified DH tables of the same arm agree", "[kinematics][fk]") {
  const SerialChain ur_std = SerialChain::FromDh(Ur5eStandard());
  const SerialChain ur_mod = SerialChain::FromDh(Ur5eModified());
  const SerialChain panda_std = SerialChain::FromDh(PandaStandard());
  const SerialChain panda_mod = SerialChain::FromDh(PandaModified());
  uint64_t state = 43;
  for (int k = 0; k < 20; ++k) {
    const Eigen::VectorXd q_ur = RandomQ(ur_std, &state);
    const Eigen::VectorXd q_panda = RandomQ(panda_std, &state);
    CHECK_THAT(ur_mod.Forward(q_ur), IsometryNear(ur_std.Forward(q_ur), kFkRotTol, kFkTransTol));
    CHECK_THAT(panda_std.Forward(q_panda),
               IsometryNear(panda_mod.Forward(q_panda), kFkRotTol, kFkTransTol));
  }
}

// A SCARA arm: two revolute links of 0.4 m and 0.3 m in the horizontal plane (the second with
// a 0.2 rad joint offset), then a prismatic joint along base z from 0.1 m with a 0.3 rad fixed
// rotation and the tool flipped down (alpha = pi). Closed form:
// p = (0.4 c1 + 0.3 c12, 0.4 s1 + 0.3 s12, 0.1 + q3), R = Rz(q1 + q2 + 0.2 + 0.3) Rx(pi).
DhTable Scara() {
  DhTable table;
  table.joints = {Row("link1", 0.4, 0, 0), Row("link2", 0.3, 0, 0), Row("lift", 0, M_PI, 0.1)};
  table.joints[1].theta_rad = 0.2;
  table.joints[2].type = JointType::kPrismatic;
  table.joints[2].theta_rad = 0.3;
  table.joints[2].lower = -0.05;
  table.joints[2].upper = 0.3;
  return table;
}

// The same SCARA in modified DH: the a and alpha move one row down, the last alpha into the
// flange.
DhTable ScaraModified() {
  DhTable table = Scara();
  table.convention = DhConvention::kModified;
  table.joints[0].a_m = 0.0;
  table.joints[1].a_m = 0.4;
  table.joints[2].a_m = 0.3;
  table.joints[2].alpha_rad = 0.0;
  table.T_last_flange = Pose(Rot(M_PI, kX), Eigen::Vector3d::Zero());
  return table;
}

TEST_CASE("Prismatic joint and joint offsets (SCARA closed form)", "[kinematics][fk]") {
  const SerialChain scara = SerialChain::FromDh(Scara());
  const SerialChain scara_modified = SerialChain::FromDh(ScaraModified());
  REQUIRE(scara.JointTypes()[2] == JointType::kPrismatic);
  uint64_t state = 44;
  for (int k = 0; k < 20; ++k) {
    const Eigen::VectorXd q = RandomQ(scara, &state);
    const double q12 = q[0] + q[1] + 0.2;
    const Eigen::Isometry3d expected =
        Pose(Rot(q12 + 0.3, kZ) * Rot(M_PI, kX),
             Eigen::Vector3d(0.4 * std::cos(q[0]) + 0.3 * std::cos(q12),
                             0.4 * std::sin(q[0]) + 0.3 * std::sin(q12), 0.1 + q[2]));
    CHECK_THAT(scara.Forward(q), IsometryNear(expected, kFkRotTol, kFkTransTol));
    CHECK_THAT(scara_modified.Forward(q), IsometryNear(expected, kFkRotTol, kFkTransTol));
  }
}

TEST_CASE("T_base_link0 and the tool transform wrap the chain", "[kinematics][fk]") {
  DhTable table = Ur5eStandard();
  const SerialChain bare = SerialChain::FromDh(table);
  table.T_base_link0 = core::MakeIsometry({0.1, -0.2, 0.3}, {0.5, 0.6, -0.7});
  SerialChain mounted = SerialChain::FromDh(table);
  const Eigen::Isometry3d T_flange_tool = core::MakeIsometry({-0.4, 0.2, 0.1}, {0.0, 0.02, 0.15});
  mounted.SetTool(T_flange_tool);
  CHECK(mounted.Tool().isApprox(T_flange_tool));
  uint64_t state = 45;
  for (int k = 0; k < 10; ++k) {
    const Eigen::VectorXd q = RandomQ(bare, &state);
    CHECK_THAT(mounted.Forward(q),
               IsometryNear(table.T_base_link0 * bare.Forward(q) * T_flange_tool, kFkRotTol,
                            kFkTransTol));
  }
}

// Central differences of Forward: linear rows d t / dq, angular rows Log(R(q+h) R(q-h)^T) / 2h.
Eigen::Matrix<double, 6, Eigen::Dynamic> NumericJacobian(const SerialChain& chain,
                                                         const Eigen::VectorXd& q) {
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, chain.JointCount());
  for (int i = 0; i < chain.JointCount(); ++i) {
    Eigen::VectorXd qp = q, qm = q;
    qp[i] += kDiffStep;
    qm[i] -= kDiffStep;
    const Eigen::Isometry3d Tp = chain.Forward(qp), Tm = chain.Forward(qm);
    J.block<3, 1>(0, i) = (Tp.translation() - Tm.translation()) / (2 * kDiffStep);
    J.block<3, 1>(3, i) =
        core::LogSO3(Tp.linear() * Tm.linear().transpose()) / (2 * kDiffStep);
  }
  return J;
}

TEST_CASE("Jacobian equals central differences", "[kinematics][jacobian]") {
  const int seed = GENERATE(range(0, 10));
  uint64_t state = 8000 + static_cast<uint64_t>(seed);
  SerialChain panda = SerialChain::FromUrdfFile(kPandaUrdf, "panda_link0", "panda_link8");
  panda.SetTool(core::MakeIsometry({0.0, 0.0, -0.785}, {0.0, 0.0, 0.1034}));
  for (const SerialChain& chain :
       {SerialChain::FromDh(Ur5eStandard()), panda, SerialChain::FromDh(Scara())}) {
    const Eigen::VectorXd q = RandomQ(chain, &state);
    INFO("joints " << chain.JointCount() << " q " << q.transpose());
    const Eigen::Matrix<double, 6, Eigen::Dynamic> J = chain.Jacobian(q);
    CHECK_THAT(J, IsMatrixNear(NumericJacobian(chain, q), kJacobianTol));
  }
}

TEST_CASE("IK recovers the joints of poses from random q", "[kinematics][ik]") {
  const int seed = GENERATE(range(0, 20));
  uint64_t state = 9000 + static_cast<uint64_t>(seed);
  SerialChain panda = SerialChain::FromDh(PandaModified());
  panda.SetTool(core::MakeIsometry({0.0, 0.0, -0.785}, {0.0, 0.0, 0.1034}));
  for (const SerialChain& chain : {SerialChain::FromDh(Ur5eStandard()), panda}) {
    const Eigen::VectorXd q_true = RandomQ(chain, &state);
    const Eigen::Isometry3d target = chain.Forward(q_true);
    Eigen::VectorXd q_seed = q_true;
    for (int i = 0; i < chain.JointCount(); ++i) q_seed[i] += 0.6 * core::Uniform01(&state) - 0.3;
    const IkResult result = chain.InverseKinematics(target, q_seed);
    INFO("joints " << chain.JointCount() << ": " << result.message);
    REQUIRE(result.converged);
    CHECK(result.rotation_error_rad < kIkTol);
    CHECK(result.translation_error_m < kIkTol);
    CHECK_THAT(chain.Forward(result.q), IsometryNear(target, kIkTol, kIkTol));
    CHECK((result.q.array() >= chain.LowerLimits().array()).all());
    CHECK((result.q.array() <= chain.UpperLimits().array()).all());
  }
}

TEST_CASE("IK reports failure for an unreachable pose", "[kinematics][ik]") {
  const SerialChain ur5e = SerialChain::FromDh(Ur5eStandard());
  // 3 m from the base: the UR5e reaches about 1 m.
  const Eigen::Isometry3d target = Pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d(3, 0, 0.5));
  const IkResult result = ur5e.InverseKinematics(target, Eigen::VectorXd::Constant(6, 0.3));
  CHECK_FALSE(result.converged);
  CHECK(result.translation_error_m > 1.5);
  CHECK(result.q.allFinite());
  CHECK(result.iterations >= 1);
  CHECK_THAT(result.message, Contains("translation error"));
  CHECK(result.translation_error_m ==
        Approx((ur5e.Forward(result.q).translation() - target.translation()).norm()));
}

TEST_CASE("IK keeps to the joint limits unless told not to", "[kinematics][ik]") {
  // Shoulder pan limited to [-0.5, 0.5] rad; the target needs 1.0 rad (the other IK branches
  // of a UR arm turn the shoulder by about pi, also outside).
  DhTable table = Ur5eStandard();
  table.joints[0].lower = -0.5;
  table.joints[0].upper = 0.5;
  const SerialChain ur5e = SerialChain::FromDh(table);
  const Eigen::VectorXd q_true = Q({1.0, -1.2, 1.4, -0.9, 1.1, 0.4});
  const Eigen::Isometry3d target = ur5e.Forward(q_true);
  const Eigen::VectorXd q_seed = q_true + Eigen::VectorXd::Constant(6, 0.1);
  const IkResult limited = ur5e.InverseKinematics(target, q_seed);
  CHECK_FALSE(limited.converged);
  CHECK(limited.q[0] <= 0.5);
  CHECK(limited.translation_error_m > 1e-3);
  IkOptions options;
  options.respect_limits = false;
  const IkResult free = ur5e.InverseKinematics(target, q_seed, options);
  INFO(free.message);
  CHECK(free.converged);
  CHECK_THAT(ur5e.Forward(free.q), IsometryNear(target, kIkTol, kIkTol));
}

TEST_CASE("IkOptions::Validate names the field", "[kinematics][ik]") {
  IkOptions options;
  CHECK_NOTHROW(options.Validate());
  options.max_iterations = 0;
  CHECK_THROWS_WITH(options.Validate(), Contains("max_iterations"));
  options = IkOptions();
  options.tolerance_m = -1;
  CHECK_THROWS_WITH(options.Validate(), Contains("tolerance_m"));
  options = IkOptions();
  options.tolerance_rad = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(options.Validate(), Contains("tolerance_rad"));
}

TEST_CASE("DhTable::Validate names the joint and the field", "[kinematics][dh]") {
  DhTable table = Ur5eStandard();
  table.joints[2].a_m = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(SerialChain::FromDh(table), std::invalid_argument);
  CHECK_THROWS_WITH(table.Validate(), Contains("joints[2]") && Contains("'elbow'") &&
                                          Contains("a_m"));
  table = Ur5eStandard();
  table.joints[4].name = "wrist_1";
  CHECK_THROWS_WITH(table.Validate(), Contains("joints[4]") && Contains("duplicates joints[3]"));
  table = Ur5eStandard();
  table.joints[1].lower = 1.0;
  table.joints[1].upper = -1.0;
  CHECK_THROWS_WITH(table.Validate(), Contains("joints[1]") && Contains("lower"));
  table = Ur5eStandard();
  table.joints[0].name.clear();
  CHECK_THROWS_WITH(table.Validate(), Contains("joints[0]") && Contains("name is empty"));
  table = Ur5eStandard();
  table.T_last_flange.linear() *= 2.0;
  CHECK_THROWS_WITH(table.Validate(), Contains("T_last_flange"));
  CHECK_THROWS_WITH(DhTable().Validate(), Contains("empty"));
}

// --- URDF ---

std::string Link(const std::string& name) { return "<link name=\"" + name + "\"/>"; }
std::string UrdfJoint(const std::string& name, const std::string& type, const std::string& parent,
                      const std::string& child, const std::string& extra) {
  return "<joint name=\"" + name + "\" type=\"" + type + "\"><parent link=\"" + parent +
         "\"/><child link=\"" + child + "\"/>" + extra + "</joint>";
}

// base -fixed(up 0.5)-> l1 -continuous about z-> l2 -prismatic along y (from x 0.2)-> tip.
std::string SmallUrdf(const std::string& second_type = "prismatic") {
  return "<robot name=\"small\">" + Link("base") + Link("l1") + Link("l2") + Link("tip") +
         UrdfJoint("mount", "fixed", "base", "l1", "<origin xyz=\"0 0 0.5\"/>") +
         UrdfJoint("spin", "continuous", "l1", "l2", "<axis xyz=\"0 0 2\"/>") +
         UrdfJoint("slide", second_type, "l2", "tip",
                   "<origin xyz=\"0.2 0 0\"/><axis xyz=\"0 1 0\"/>"
                   "<limit lower=\"-0.1\" upper=\"0.4\" effort=\"1\" velocity=\"1\"/>") +
         "</robot>";
}

TEST_CASE("URDF: fixed joints folded, continuous unlimited, prismatic axis", "[kinematics][urdf]") {
  const SerialChain chain = SerialChain::FromUrdfString(SmallUrdf(), "base", "tip", "small.urdf");
  REQUIRE(chain.JointCount() == 2);
  CHECK(chain.JointNames() == std::vector<std::string>{"spin", "slide"});
  CHECK(chain.JointTypes() == std::vector<JointType>{JointType::kRevolute, JointType::kPrismatic});
  CHECK(chain.LowerLimits()[0] == -std::numeric_limits<double>::infinity());
  CHECK(chain.UpperLimits()[0] == std::numeric_limits<double>::infinity());
  CHECK(chain.LowerLimits()[1] == -0.1);
  CHECK(chain.UpperLimits()[1] == 0.4);
  const double spin = 0.7, slide = 0.25;
  const Eigen::Isometry3d expected =
      Pose(Rot(spin, kZ), Rot(spin, kZ) * Eigen::Vector3d(0.2, slide, 0) + Eigen::Vector3d(0, 0, 0.5));
  CHECK_THAT(chain.Forward(Q({spin, slide})), IsometryNear(expected, kFkRotTol, kFkTransTol));
  // A sub-chain ending at an intermediate link.
  CHECK(SerialChain::FromUrdfString(SmallUrdf(), "l1", "l2", "small.urdf").JointCount() == 1);
}

TEST_CASE("URDF: malformed XML names the file", "[kinematics][urdf]") {
  test::TempDir dir("robot_urdf");
  const std::string path = dir.Write("broken.urdf", "<robot name=\"x\"><link name=\"a\">");
  CHECK_THROWS_AS(SerialChain::FromUrdfFile(path, "a", "a"), KinematicsError);
  CHECK_THROWS_MATCHES(SerialChain::FromUrdfFile(path, "a", "a"), Error,
                       test::HasErrorKind(ErrorKind::kKinematics));
  CHECK_THROWS_WITH(SerialChain::FromUrdfFile(path, "a", "a"),
                    Contains(path) && Contains("parse failure"));
}

TEST_CASE("URDF: unreadable file names the file", "[kinematics][urdf]") {
  test::TempDir dir("robot_urdf");
  const std::string path = dir.Path("absent.urdf");
  CHECK_THROWS_MATCHES(SerialChain::FromUrdfFile(path, "a", "b"), Error,
                       test::HasErrorKind(ErrorKind::kKinematics));
  CHECK_THROWS_WITH(SerialChain::FromUrdfFile(path, "a", "b"),
                    Contains(path) && Contains("cannot open"));
}

TEST_CASE("URDF: unknown base or tip link names the file and the link", "[kinematics][urdf]") {
  test::TempDir dir("robot_urdf");
  const std::string path = dir.Write("small.urdf", SmallUrdf());
  CHECK_THROWS_WITH(SerialChain::FromUrdfFile(path, "world", "tip"),
                    Contains(path) && Contains("unknown base link 'world'"));
  CHECK_THROWS_WITH(SerialChain::FromUrdfFile(path, "base", "gripper"),
                    Contains(path) && Contains("unknown tip link 'gripper'"));
}

TEST_CASE("URDF: no path from base to tip names the file", "[kinematics][urdf]") {
  test::TempDir dir("robot_urdf");
  const std::string path = dir.Write("small.urdf", SmallUrdf());
  CHECK_THROWS_WITH(SerialChain::FromUrdfFile(path, "tip", "base"),
                    Contains(path) && Contains("no path"));
  // Only a fixed joint between the two links.
  CHECK_THROWS_WITH(SerialChain::FromUrdfFile(path, "base", "l1"),
                    Contains(path) && Contains("no moving joint"));
}

TEST_CASE("URDF: floating and planar joints on the path are refused", "[kinematics][urdf]") {
  test::TempDir dir("robot_urdf");
  for (const std::string type : {"floating", "planar"}) {
    const std::string path = dir.Write(type + ".urdf", SmallUrdf(type));
    INFO(type);
    CHECK_THROWS_AS(SerialChain::FromUrdfFile(path, "base", "tip"), KinematicsError);
    CHECK_THROWS_WITH(SerialChain::FromUrdfFile(path, "base", "tip"),
                      Contains(path) && Contains("joint 'slide' (" + type + ")"));
    // Off the path it does not matter.
    CHECK(SerialChain::FromUrdfFile(path, "base", "l2").JointCount() == 1);
  }
}

// --- JointResolver ---

SerialChain Ur5e() { return SerialChain::FromDh(Ur5eStandard()); }

JointState Message(const SerialChain& chain, const Eigen::VectorXd& q) {
  JointState state;
  state.utime = 1'000;
  state.names = chain.JointNames();
  state.positions.assign(q.data(), q.data() + q.size());
  return state;
}

TEST_CASE("JointResolver maps names in any order to the chain's order", "[kinematics][joints]") {
  const SerialChain chain = Ur5e();
  JointResolver resolver(chain);
  const Eigen::VectorXd q = Q({0.1, -0.2, 0.3, -0.4, 0.5, -0.6});
  JointState state = Message(chain, q);
  JointResolution resolution = resolver.Resolve(state);
  REQUIRE(resolution.rejection == JointRejection::kNone);
  CHECK(resolution.message.empty());
  CHECK_THAT(resolution.q, IsMatrixNear(q, 0.0));
  // A driver listing the joints in reverse; then back to the original order (cache changes).
  std::reverse(state.names.begin(), state.names.end());
  std::reverse(state.positions.begin(), state.positions.end());
  for (int round = 0; round < 2; ++round) {
    resolution = resolver.Resolve(state);
    REQUIRE(resolution.rejection == JointRejection::kNone);
    CHECK_THAT(resolution.q, IsMatrixNear(q, 0.0));
  }
  resolution = resolver.Resolve(Message(chain, q));
  REQUIRE(resolution.rejection == JointRejection::kNone);
  CHECK_THAT(resolution.q, IsMatrixNear(q, 0.0));
}

TEST_CASE("JointResolver: names and positions of different sizes", "[kinematics][joints]") {
  const SerialChain chain = Ur5e();
  JointResolver resolver(chain);
  JointState state = Message(chain, Eigen::VectorXd::Zero(6));
  state.positions.pop_back();
  const JointResolution resolution = resolver.Resolve(state);
  CHECK(resolution.rejection == JointRejection::kSizeMismatch);
  CHECK_THAT(resolution.message, Contains("6 names") && Contains("5 positions"));
}

TEST_CASE("JointResolver: a missing joint", "[kinematics][joints]") {
  const SerialChain chain = Ur5e();
  JointResolver resolver(chain);
  JointState state = Message(chain, Eigen::VectorXd::Zero(6));
  state.names.erase(state.names.begin() + 2);
  state.positions.erase(state.positions.begin() + 2);
  const JointResolution resolution = resolver.Resolve(state);
  CHECK(resolution.rejection == JointRejection::kMissingJoint);
  CHECK_THAT(resolution.message, Contains("missing joint 'elbow'"));
  // The cached rejection is reported again for the same name order.
  CHECK(resolver.Resolve(state).rejection == JointRejection::kMissingJoint);
}

TEST_CASE("JointResolver: a duplicated joint", "[kinematics][joints]") {
  const SerialChain chain = Ur5e();
  JointResolver resolver(chain);
  JointState state = Message(chain, Eigen::VectorXd::Zero(6));
  state.names[4] = "wrist_1";
  const JointResolution resolution = resolver.Resolve(state);
  CHECK(resolution.rejection == JointRejection::kDuplicateJoint);
  CHECK_THAT(resolution.message, Contains("duplicate joint 'wrist_1'") && Contains("3 and 4"));
}

TEST_CASE("JointResolver: an extra joint the chain does not have", "[kinematics][joints]") {
  const SerialChain chain = Ur5e();
  JointState state = Message(chain, Q({0.1, -0.2, 0.3, -0.4, 0.5, -0.6}));
  state.names.insert(state.names.begin() + 1, "gripper_finger");
  state.positions.insert(state.positions.begin() + 1, 0.02);
  JointResolver strict(chain);
  const JointResolution resolution = strict.Resolve(state);
  CHECK(resolution.rejection == JointRejection::kUnknownJoint);
  CHECK_THAT(resolution.message, Contains("unknown joint 'gripper_finger'"));
  // Opt-in: extra joints ignored.
  JointResolverOptions options;
  options.ignore_unknown_joints = true;
  JointResolver lenient(chain, options);
  const JointResolution accepted = lenient.Resolve(state);
  REQUIRE(accepted.rejection == JointRejection::kNone);
  CHECK_THAT(accepted.q, IsMatrixNear(Q({0.1, -0.2, 0.3, -0.4, 0.5, -0.6}), 0.0));
}

TEST_CASE("JointResolver: a NaN position", "[kinematics][joints]") {
  const SerialChain chain = Ur5e();
  JointResolver resolver(chain);
  JointState state = Message(chain, Eigen::VectorXd::Zero(6));
  state.positions[3] = std::numeric_limits<double>::quiet_NaN();
  const JointResolution resolution = resolver.Resolve(state);
  CHECK(resolution.rejection == JointRejection::kNotFinite);
  CHECK_THAT(resolution.message, Contains("'wrist_1'") && Contains("nan"));
}

TEST_CASE("JointResolver: a position beyond the limits", "[kinematics][joints]") {
  const SerialChain chain = SerialChain::FromDh(PandaModified());
  JointResolver resolver(chain);
  JointState state = Message(chain, Q({0, 0, 0, -1.5, 0, 1.5, 0}));
  REQUIRE(resolver.Resolve(state).rejection == JointRejection::kNone);
  // Within the float-rounding tolerance: accepted.
  state.positions[5] = 3.7525 + 5e-7;
  REQUIRE(resolver.Resolve(state).rejection == JointRejection::kNone);
  state.positions[5] = 3.8;
  const JointResolution resolution = resolver.Resolve(state);
  CHECK(resolution.rejection == JointRejection::kOutOfLimits);
  CHECK_THAT(resolution.message,
             Contains("'panda_joint6'") && Contains("3.8") && Contains("3.7525"));
}

TEST_CASE("JointRejection names", "[kinematics][joints]") {
  CHECK(std::string(ToString(JointRejection::kNone)) == "none");
  CHECK(std::string(ToString(JointRejection::kOutOfLimits)) == "out of limits");
  CHECK(std::string(ToString(JointRejection::kTimeNotIncreasing)) == "time not increasing");
}

}  // namespace
}  // namespace handeye::robot
