#include "handeye/robot/joint_pose_buffer.h"

#include <atomic>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <limits>
#include <stdexcept>
#include <string>

#include <catch2/catch.hpp>

#include "handeye/core/synthetic.h"
#include "support/matchers.h"

// Counts every heap allocation of the test binary (operator new and Eigen both end in malloc):
// this executable's malloc interposes glibc's and forwards to it, so free stays glibc's.
extern "C" void* __libc_malloc(std::size_t size);
namespace {
std::atomic<long> g_mallocs{0};
}  // namespace
extern "C" void* malloc(std::size_t size) {
  g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(size);
}

namespace handeye::robot {
namespace {

using Catch::Contains;
using test::IsMatrixNear;
using test::IsometryNear;

// Linear interpolation of values ~1 rad and one FK of 7 products: a few ulps.
constexpr double kExactTol = 1e-12;

const std::string kPandaUrdf = std::string(HANDEYE_SOURCE_DIR) + "/config/robots/panda.urdf";

SerialChain Panda() { return SerialChain::FromUrdfFile(kPandaUrdf, "panda_link0", "panda_link8"); }

// Joints moving at constant velocity from a mid-range configuration of the Panda.
struct ConstantVelocity {
  Eigen::VectorXd q0;
  Eigen::VectorXd v;  // rad/s
  Eigen::VectorXd At(int64_t utime) const { return q0 + 1e-6 * static_cast<double>(utime) * v; }
};
ConstantVelocity RandomMotion(const SerialChain& chain, uint64_t* state) {
  ConstantVelocity m;
  m.q0 = 0.5 * (chain.LowerLimits() + chain.UpperLimits());
  m.v.resize(chain.JointCount());
  for (int i = 0; i < chain.JointCount(); ++i) m.v[i] = 0.5 * (core::Uniform01(state) - 0.5);
  return m;
}

JointPoseBuffer BufferOfCapacity(const SerialChain& chain, int capacity) {
  JointPoseBuffer::Options options;
  options.capacity = capacity;
  return JointPoseBuffer(chain, options);
}

JointState State(const SerialChain& chain, int64_t utime, const Eigen::VectorXd& q) {
  JointState state;
  state.utime = utime;
  state.names = chain.JointNames();
  state.positions.assign(q.data(), q.data() + q.size());
  return state;
}

TEST_CASE("PoseAt interpolates the joints, then FK: exact at constant joint velocity",
          "[buffer]") {
  const int seed = GENERATE(range(0, 10));
  uint64_t rng = 300 + static_cast<uint64_t>(seed);
  const SerialChain chain = Panda();
  const ConstantVelocity motion = RandomMotion(chain, &rng);
  JointPoseBuffer buffer(chain, JointPoseBuffer::Options());
  constexpr int64_t kPeriodUs = 4'000;  // 250 Hz
  for (int64_t utime = 0; utime <= 400'000; utime += kPeriodUs) {
    REQUIRE(buffer.Add(State(chain, utime, motion.At(utime))) == JointRejection::kNone);
  }
  CHECK(buffer.Size() == 101);
  for (int64_t utime = kPeriodUs / 2; utime < 400'000; utime += 10 * kPeriodUs + 1'234) {
    INFO("utime " << utime);
    const PoseAtResult pose = buffer.PoseAt(utime);
    REQUIRE(pose.status == PoseStatus::kOk);
    CHECK_THAT(pose.T_base_ee,
               IsometryNear(chain.Forward(motion.At(utime)), kExactTol, kExactTol));
    const JointsAtResult joints = buffer.JointsAt(utime);
    REQUIRE(joints.status == PoseStatus::kOk);
    CHECK_THAT(joints.q, IsMatrixNear(motion.At(utime), kExactTol));
  }
  // A stored stamp returns the stored state.
  CHECK_THAT(buffer.JointsAt(8'000).q, IsMatrixNear(motion.At(8'000), 0.0));
  CHECK_THAT(buffer.PoseAt(400'000).T_base_ee,
             IsometryNear(chain.Forward(motion.At(400'000)), 0.0, 0.0));
}

TEST_CASE("PoseAt before the first, after the last, on an empty buffer", "[buffer]") {
  const SerialChain chain = Panda();
  JointPoseBuffer buffer(chain, JointPoseBuffer::Options());
  const Eigen::VectorXd q = 0.5 * (chain.LowerLimits() + chain.UpperLimits());
  CHECK(buffer.PoseAt(0).status == PoseStatus::kEmpty);
  REQUIRE(buffer.Add(State(chain, 100'000, q)) == JointRejection::kNone);
  REQUIRE(buffer.Add(State(chain, 110'000, q)) == JointRejection::kNone);
  CHECK(buffer.PoseAt(99'999).status == PoseStatus::kBeforeFirst);
  CHECK(buffer.PoseAt(110'001).status == PoseStatus::kAfterLast);
  CHECK(buffer.JointsAt(110'001).status == PoseStatus::kAfterLast);
  CHECK(buffer.PoseAt(100'000).status == PoseStatus::kOk);
  CHECK(buffer.PoseAt(105'000).status == PoseStatus::kOk);
  CHECK(std::string(ToString(PoseStatus::kBeforeFirst)) == "before first");
}

TEST_CASE("PoseAt refuses to interpolate across a gap", "[buffer]") {
  const SerialChain chain = Panda();
  JointPoseBuffer::Options options;
  options.max_gap_us = 20'000;
  JointPoseBuffer buffer(chain, options);
  const Eigen::VectorXd q = 0.5 * (chain.LowerLimits() + chain.UpperLimits());
  for (int64_t utime : {0, 20'000, 60'000}) {
    REQUIRE(buffer.Add(State(chain, utime, q)) == JointRejection::kNone);
  }
  CHECK(buffer.PoseAt(10'000).status == PoseStatus::kOk);  // 20 ms apart: allowed
  CHECK(buffer.PoseAt(20'001).status == PoseStatus::kGap);
  CHECK(buffer.PoseAt(59'999).status == PoseStatus::kGap);
  CHECK(buffer.JointsAt(40'000).status == PoseStatus::kGap);
  // The states at both ends of the gap are still exact.
  CHECK(buffer.PoseAt(20'000).status == PoseStatus::kOk);
  CHECK(buffer.PoseAt(60'000).status == PoseStatus::kOk);
}

TEST_CASE("A stamp going backwards is rejected and counted, the buffer intact", "[buffer]") {
  const SerialChain chain = Panda();
  JointPoseBuffer buffer(chain, JointPoseBuffer::Options());
  const Eigen::VectorXd q_a = 0.5 * (chain.LowerLimits() + chain.UpperLimits());
  const Eigen::VectorXd q_b = q_a + Eigen::VectorXd::Constant(7, 0.1);
  REQUIRE(buffer.Add(State(chain, 10'000, q_a)) == JointRejection::kNone);
  REQUIRE(buffer.Add(State(chain, 20'000, q_b)) == JointRejection::kNone);
  // Checked before the joints: q_b + q_b is also out of limits.
  CHECK(buffer.Add(State(chain, 15'000, q_b + q_b)) == JointRejection::kTimeNotIncreasing);
  CHECK_THAT(buffer.LastRejectionMessage(), Contains("15000") && Contains("20000"));
  CHECK(buffer.Add(State(chain, 20'000, q_a)) == JointRejection::kTimeNotIncreasing);
  CHECK(buffer.Rejected(JointRejection::kTimeNotIncreasing) == 2);
  CHECK(buffer.Rejected(JointRejection::kOutOfLimits) == 0);
  CHECK(buffer.Rejected(JointRejection::kNone) == 0);
  CHECK(buffer.Accepted() == 2);
  CHECK(buffer.Size() == 2);
  CHECK(buffer.LastUtime() == 20'000);
  CHECK_THAT(buffer.JointsAt(15'000).q, IsMatrixNear(Eigen::VectorXd(0.5 * (q_a + q_b)), kExactTol));
  CHECK_THAT(buffer.JointsAt(20'000).q, IsMatrixNear(q_b, 0.0));
}

TEST_CASE("A stamp far in the past is a driver restart: the buffer starts over", "[buffer]") {
  // Without this, one wild stamp in the future would block every later message for good.
  const SerialChain chain = Panda();
  JointPoseBuffer buffer(chain, JointPoseBuffer::Options());
  const Eigen::VectorXd q = 0.5 * (chain.LowerLimits() + chain.UpperLimits());
  REQUIRE(buffer.Add(State(chain, 10'000, q)) == JointRejection::kNone);
  REQUIRE(buffer.Add(State(chain, 4'000'000'000'000'000, q)) == JointRejection::kNone);
  CHECK(buffer.Add(State(chain, 20'000, q)) == JointRejection::kNone);
  CHECK(buffer.Restarts() == 1);
  CHECK(buffer.Size() == 1);
  CHECK(buffer.FirstUtime() == 20'000);
  CHECK(buffer.Add(State(chain, 30'000, q)) == JointRejection::kNone);
  CHECK(buffer.JointsAt(25'000).status == PoseStatus::kOk);
  // A late message within the restart window is still just late.
  CHECK(buffer.Add(State(chain, 25'000, q)) == JointRejection::kTimeNotIncreasing);
  CHECK(buffer.Restarts() == 1);
}

TEST_CASE("Stamps outside [0, 2^62] are rejected before any arithmetic on them", "[buffer]") {
  const SerialChain chain = Panda();
  JointPoseBuffer buffer(chain, JointPoseBuffer::Options());
  const Eigen::VectorXd q = 0.5 * (chain.LowerLimits() + chain.UpperLimits());
  for (const int64_t utime : {int64_t{-1}, int64_t{-5}, std::numeric_limits<int64_t>::min() + 1,
                              std::numeric_limits<int64_t>::max()}) {
    CHECK(buffer.Add(State(chain, utime, q)) == JointRejection::kTimeInvalid);
  }
  CHECK_THAT(buffer.LastRejectionMessage(), Contains("is not in [0, 2^62]"));
  CHECK(buffer.Rejected(JointRejection::kTimeInvalid) == 4);
  CHECK(buffer.Size() == 0);
}

TEST_CASE("A continuous joint is interpolated the short way across the wrap", "[buffer]") {
  // A driver reporting a continuous joint in [-pi, pi]: 3.13 then -3.13 is a 0.023 rad turn.
  DhTable table;
  DhJoint j;
  j.name = "spin";  // unlimited revolute: continuous
  j.a_m = 0.5;
  table.joints.push_back(j);
  const SerialChain chain = SerialChain::FromDh(table);
  JointPoseBuffer buffer(chain, JointPoseBuffer::Options());
  REQUIRE(buffer.Add(State(chain, 1000, Eigen::VectorXd::Constant(1, 3.13))) == JointRejection::kNone);
  REQUIRE(buffer.Add(State(chain, 5000, Eigen::VectorXd::Constant(1, -3.13))) == JointRejection::kNone);
  const double mid = buffer.JointsAt(3000).q[0];
  CHECK(std::abs(std::remainder(mid - M_PI, 2.0 * M_PI)) < kExactTol);
  // The pose is that of the short way: the link points along -x.
  CHECK(buffer.PoseAt(3000).T_base_ee.translation().x() == Approx(-0.5));
}

TEST_CASE("Rejected joint states are counted per reason and leave the buffer as it was",
          "[buffer]") {
  const SerialChain chain = Panda();
  JointPoseBuffer buffer(chain, JointPoseBuffer::Options());
  const Eigen::VectorXd q = 0.5 * (chain.LowerLimits() + chain.UpperLimits());
  REQUIRE(buffer.Add(State(chain, 0, q)) == JointRejection::kNone);

  JointState missing = State(chain, 1'000, q);
  missing.names.pop_back();
  missing.positions.pop_back();
  CHECK(buffer.Add(missing) == JointRejection::kMissingJoint);
  CHECK_THAT(buffer.LastRejectionMessage(), Contains("'panda_joint7'"));

  JointState out = State(chain, 2'000, q);
  out.positions[3] = 0.5;  // joint 4 lies in [-3.0718, -0.0698]
  CHECK(buffer.Add(out) == JointRejection::kOutOfLimits);
  CHECK_THAT(buffer.LastRejectionMessage(), Contains("'panda_joint4'"));

  JointState nan = State(chain, 3'000, q);
  nan.positions[0] = std::numeric_limits<double>::quiet_NaN();
  CHECK(buffer.Add(nan) == JointRejection::kNotFinite);

  CHECK(buffer.Rejected(JointRejection::kMissingJoint) == 1);
  CHECK(buffer.Rejected(JointRejection::kOutOfLimits) == 1);
  CHECK(buffer.Rejected(JointRejection::kNotFinite) == 1);
  CHECK(buffer.Accepted() == 1);
  CHECK(buffer.Size() == 1);
  CHECK(buffer.LastUtime() == 0);
  // A good state after the rejected ones is accepted.
  CHECK(buffer.Add(State(chain, 4'000, q)) == JointRejection::kNone);
}

TEST_CASE("The ring buffer drops the oldest state when full", "[buffer]") {
  const SerialChain chain = Panda();
  JointPoseBuffer buffer = BufferOfCapacity(chain, 4);
  uint64_t rng = 9;
  const ConstantVelocity motion = RandomMotion(chain, &rng);
  for (int k = 0; k < 10; ++k) {
    REQUIRE(buffer.Add(State(chain, 1'000 * k, motion.At(1'000 * k))) == JointRejection::kNone);
  }
  CHECK(buffer.Size() == 4);
  CHECK(buffer.Dropped() == 6);
  CHECK(buffer.Accepted() == 10);
  CHECK(buffer.FirstUtime() == 6'000);
  CHECK(buffer.LastUtime() == 9'000);
  CHECK(buffer.PoseAt(5'999).status == PoseStatus::kBeforeFirst);
  for (int64_t utime : {6'000, 6'500, 7'250, 8'999, 9'000}) {
    INFO("utime " << utime);
    CHECK_THAT(buffer.JointsAt(utime).q, IsMatrixNear(motion.At(utime), kExactTol));
  }
}

TEST_CASE("Add and PoseAt do not allocate after warm-up", "[buffer]") {
  const SerialChain chain = Panda();
  JointPoseBuffer buffer = BufferOfCapacity(chain, 8);
  uint64_t rng = 10;
  const ConstantVelocity motion = RandomMotion(chain, &rng);
  JointState state = State(chain, 0, motion.At(0));
  REQUIRE(buffer.Add(state) == JointRejection::kNone);  // warm-up: the resolver maps the names
  Eigen::VectorXd q(chain.JointCount());
  constexpr int kSteps = 100;  // wraps the ring many times
  Eigen::MatrixXd positions(chain.JointCount(), kSteps + 1);
  for (int k = 0; k <= kSteps; ++k) positions.col(k) = motion.At(1'000 * k);
  const long before = g_mallocs.load();
  int accepted = 0, ok = 0;
  for (int k = 1; k <= kSteps; ++k) {
    state.utime = 1'000 * k;
    for (int i = 0; i < chain.JointCount(); ++i) state.positions[i] = positions(i, k);
    accepted += buffer.Add(state) == JointRejection::kNone;
    ok += buffer.PoseAt(state.utime - 500).status == PoseStatus::kOk;
    ok += buffer.JointsAt(state.utime - 250, &q) == PoseStatus::kOk;
  }
  const long allocations = g_mallocs.load() - before;
  CHECK(allocations == 0);
  CHECK(accepted == 100);
  CHECK(ok == 200);
}

TEST_CASE("JointResolver: the same name order does not allocate", "[buffer][joints]") {
  const SerialChain chain = Panda();
  JointResolver resolver(chain);
  JointState state = State(chain, 0, 0.5 * (chain.LowerLimits() + chain.UpperLimits()));
  JointResolution resolution;
  REQUIRE(resolver.Resolve(state, &resolution) == JointRejection::kNone);
  const long before = g_mallocs.load();
  int accepted = 0;
  for (int k = 0; k < 100; ++k) {
    state.positions[0] = 0.001 * k;
    accepted += resolver.Resolve(state, &resolution) == JointRejection::kNone;
  }
  const long allocations = g_mallocs.load() - before;
  CHECK(allocations == 0);
  CHECK(accepted == 100);
  CHECK(resolution.q[0] == Approx(0.099));
}

TEST_CASE("JointPoseBuffer::Options::Validate names the field", "[buffer]") {
  JointPoseBuffer::Options options;
  CHECK_NOTHROW(options.Validate());
  options.max_gap_us = 0;
  CHECK_THROWS_WITH(options.Validate(), Contains("max_gap_us"));
  options = JointPoseBuffer::Options();
  options.capacity = 1;
  CHECK_THROWS_WITH(options.Validate(), Contains("capacity"));
  options = JointPoseBuffer::Options();
  options.limit_tolerance = -1e-3;
  CHECK_THROWS_WITH(options.Validate(), Contains("limit_tolerance"));
}

}  // namespace
}  // namespace handeye::robot
