#include "handeye/core/lie.h"

#include <catch2/catch.hpp>

#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::core {
namespace {

using test::IsMatrixNear;

// Exp/Log round trips lose a few ulps per operation; 1e-12 leaves two orders of margin.
constexpr double kRoundTripTol = 1e-12;

TEST_CASE("ExpSO3 and LogSO3 are inverse over the whole angle range", "[lie]") {
  const int seed = GENERATE(range(0, 20));
  uint64_t state = static_cast<uint64_t>(seed);
  for (double angle : {0.0, 1e-12, 1e-7, 1e-3, 0.5, 2.0, 3.0, M_PI - 1e-4, M_PI - 1e-9}) {
    Eigen::Vector3d axis(Uniform01(&state) - 0.5, Uniform01(&state) - 0.5, Uniform01(&state) - 0.5);
    axis.normalize();
    const Eigen::Vector3d w = angle * axis;
    const Eigen::Matrix3d R = ExpSO3(w);
    INFO("angle " << angle);
    CHECK_THAT(Eigen::Matrix3d(R.transpose() * R), IsMatrixNear(Eigen::Matrix3d::Identity().eval(), kRoundTripTol));
    // Near pi the rotation vector is only defined up to its sign ambiguity; compare rotations.
    CHECK_THAT(ExpSO3(LogSO3(R)), IsMatrixNear(R, 1e-9));
    if (angle < 3.0) CHECK_THAT(LogSO3(R), IsMatrixNear(w, kRoundTripTol));
    CHECK(RotationAngle(R) == Approx(angle).margin(1e-12));
  }
}

TEST_CASE("Right Jacobian matches central differences", "[lie]") {
  const int seed = GENERATE(range(0, 10));
  uint64_t state = static_cast<uint64_t>(seed) + 100;
  const Eigen::Vector3d w(Uniform01(&state) - 0.5, Uniform01(&state) - 0.5, 2.0 * Uniform01(&state));
  const double h = 1e-6;
  Eigen::Matrix3d numeric;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d dw = Eigen::Vector3d::Zero();
    dw(k) = h;
    // ExpSO3(w)^T ExpSO3(w + dw) = ExpSO3(Jr dw) for small dw.
    const Eigen::Vector3d plus = LogSO3(ExpSO3(w).transpose() * ExpSO3(w + dw));
    const Eigen::Vector3d minus = LogSO3(ExpSO3(w).transpose() * ExpSO3(w - dw));
    numeric.col(k) = (plus - minus) / (2.0 * h);
  }
  // Central differences at h = 1e-6 are accurate to ~1e-9.
  CHECK_THAT(RightJacobianSO3(w), IsMatrixNear(numeric, 1e-8));
  CHECK_THAT(Eigen::Matrix3d(RightJacobianInverseSO3(w) * RightJacobianSO3(w)),
             IsMatrixNear(Eigen::Matrix3d::Identity().eval(), 1e-12));
}

TEST_CASE("ProjectToSO3 returns the nearest rotation", "[lie]") {
  uint64_t state = 7;
  const Eigen::Matrix3d R = ExpSO3(Eigen::Vector3d(0.3, -1.2, 0.7));
  Eigen::Matrix3d noisy = R;
  for (int i = 0; i < 9; ++i) noisy.data()[i] += 1e-3 * (Uniform01(&state) - 0.5);
  const Eigen::Matrix3d P = ProjectToSO3(2.5 * noisy);
  CHECK(P.determinant() == Approx(1.0).margin(1e-12));
  CHECK(RotationAngle(P.transpose() * R) < 2e-3);
  // A reflection (det -1) still projects to a proper rotation.
  CHECK(ProjectToSO3(-R).determinant() == Approx(1.0).margin(1e-12));
}

}  // namespace
}  // namespace handeye::core
