#include "handeye/core/kronecker_accumulator.h"

#include <cstring>

#include <catch2/catch.hpp>

#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::core {
namespace {

using test::IsMatrixNear;

// Sums of a few hundred O(1) products agree with recomputation to a few ulps of their size.
constexpr double kIncrementalTol = 1e-12;

Eigen::Matrix3d Kron3Rows(const Eigen::Matrix3d& R_A, const Eigen::Matrix3d& R_B,
                          const Eigen::Matrix3d& R_X) {
  return R_A * R_X * R_B.transpose();
}

TEST_CASE("RotationRows is the column-major Kronecker form of R_A R_X R_B^T = R_X",
          "[accumulator]") {
  const int seed = GENERATE(range(0, 10));
  uint64_t state = static_cast<uint64_t>(seed);
  const Eigen::Matrix3d R_A = RandomProtocolPose(&state, 0.1, 3.0, 0, 1).linear();
  const Eigen::Matrix3d R_B = RandomProtocolPose(&state, 0.1, 3.0, 0, 1).linear();
  const Eigen::Matrix3d V = RandomProtocolPose(&state, 0.1, 3.0, 0, 1).linear() * 1.7;
  // M vec_c(V) = vec_c(V - R_A V R_B^T).
  const Vector9d lhs = RotationRows(R_A, R_B) * VecC(V);
  const Vector9d rhs = VecC(V - Kron3Rows(R_A, R_B, V));
  CHECK_THAT(lhs, IsMatrixNear(rhs, 1e-14));
  // The row-major (paper) form would be R_A (x) R_B on vec_r; check that it differs, so a
  // porting mix-up cannot pass.
  Matrix9d paper;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) paper.block<3, 3>(3 * a, 3 * b) = R_A(a, b) * R_B;
  const Vector9d wrong = VecC(V) - paper * VecC(V);
  CHECK((wrong - rhs).norm() > 1e-3);
}

TEST_CASE("Incremental accumulation equals batch recomputation", "[accumulator]") {
  const int seed = GENERATE(range(0, 5));
  const SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, static_cast<uint64_t>(seed));
  const auto pairs = MakePairs(Setup::kEyeInHand, data.stations, PairPolicy::kAll);
  KroneckerAccumulator acc;
  for (const auto& p : pairs) REQUIRE(acc.Add(p));
  Matrix9d Q = Matrix9d::Zero();
  for (const auto& p : pairs) {
    const Matrix9d M = RotationRows(p.A.linear(), p.B.linear());
    Q += M.transpose() * M;
  }
  CHECK(acc.PairCount() == static_cast<int64_t>(pairs.size()));
  CHECK_THAT(acc.RotationBlock(), IsMatrixNear(Q, kIncrementalTol * Q.norm()));
}

TEST_CASE("Forgetting weights pairs geometrically, lazily per segment", "[accumulator]") {
  const SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, 3);
  const auto pairs = MakePairs(Setup::kEyeInHand, data.stations, PairPolicy::kAll);
  KroneckerAccumulator::Options o;
  o.forgetting = 0.9;
  KroneckerAccumulator lazy(o);
  Matrix13d expected0 = Matrix13d::Zero();
  Matrix13d expected1 = Matrix13d::Zero();
  for (size_t k = 0; k < pairs.size(); ++k) {
    MotionPair p = pairs[k];
    p.segment = (k % 3 == 0) ? 1 : 0;
    REQUIRE(lazy.Add(p));
    KroneckerAccumulator single;
    single.Add(p);
    const Matrix13d c = single.Total().N_X;
    expected0 *= 0.9;
    expected1 *= 0.9;
    (p.segment == 0 ? expected0 : expected1) += c;
  }
  const auto segments = lazy.Segments();
  REQUIRE(segments.size() == 2);
  CHECK_THAT(segments[0].N_X, IsMatrixNear(expected0, kIncrementalTol * expected0.norm()));
  CHECK_THAT(segments[1].N_X, IsMatrixNear(expected1, kIncrementalTol * expected1.norm()));
  double w = 0;
  for (size_t k = 0; k < pairs.size(); ++k) w = 0.9 * w + 1.0;
  CHECK(lazy.Weight() == Approx(w).epsilon(1e-14));
}

TEST_CASE("Serialise and restore is bit-exact; corruption is refused", "[accumulator]") {
  const SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, 11);
  KroneckerAccumulator::Options o;
  o.forgetting = 0.97;
  KroneckerAccumulator acc(o);
  for (const auto& p : MakePairs(Setup::kEyeInHand, data.stations, PairPolicy::kAll)) acc.Add(p);
  const std::string image = acc.Serialize();

  KroneckerAccumulator restored;
  std::string error;
  REQUIRE(restored.Deserialize(image, &error));
  CHECK(restored.Serialize() == image);
  CHECK(restored.options().forgetting == 0.97);

  SECTION("a flipped byte fails the checksum and leaves the target untouched") {
    std::string bad = image;
    bad[100] ^= 0x20;
    KroneckerAccumulator target;
    const std::string before = target.Serialize();
    CHECK_FALSE(target.Deserialize(bad, &error));
    CHECK_THAT(error, Catch::Contains("checksum"));
    CHECK(target.Serialize() == before);
  }
  SECTION("truncation is refused") {
    KroneckerAccumulator target;
    CHECK_FALSE(target.Deserialize(image.substr(0, image.size() / 2), &error));
    CHECK_THAT(error, Catch::Contains("checksum") || Catch::Contains("truncated"));
    CHECK_FALSE(target.Deserialize(image.substr(0, 6), &error));
    CHECK_THAT(error, Catch::Contains("truncated"));
  }
  SECTION("a checksum-valid image with an impossible epoch is refused") {
    KroneckerAccumulator one;
    MotionPair p;
    p.A = MakeIsometry(Eigen::Vector3d(0.1, 0.2, 0.3), Eigen::Vector3d(0.1, 0, 0));
    p.B = p.A;
    one.Add(p);
    std::string forged = one.Serialize();
    // Segment epoch sits after: magic, version, forgetting, max_segments, weight, pair count,
    // 81 + 9 doubles, segment count, segment id.
    const size_t epoch_at = 4 + 4 + 8 + 4 + 8 + 8 + 90 * 8 + 4 + 4;
    const int64_t bad_epoch = -1000;
    std::memcpy(&forged[epoch_at], &bad_epoch, sizeof(bad_epoch));
    // Re-seal with a valid checksum so that only the content check can catch it.
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i + 8 < forged.size(); ++i) {
      h ^= static_cast<unsigned char>(forged[i]);
      h *= 1099511628211ull;
    }
    std::memcpy(&forged[forged.size() - 8], &h, sizeof(h));
    KroneckerAccumulator target;
    CHECK_FALSE(target.Deserialize(forged, &error));
    CHECK_THAT(error, Catch::Contains("epoch -1000"));
  }
  SECTION("a foreign file is refused by its magic") {
    KroneckerAccumulator target;
    CHECK_FALSE(target.Deserialize(std::string(200, 'x'), &error));
    CHECK_THAT(error, Catch::Contains("magic"));
  }
}

TEST_CASE("Non-finite pairs and segments beyond the limit are refused", "[accumulator]") {
  KroneckerAccumulator::Options o;
  o.max_segments = 2;
  KroneckerAccumulator acc(o);
  MotionPair p;
  p.A = MakeIsometry(Eigen::Vector3d(0.1, 0.2, 0.3), Eigen::Vector3d(0.1, 0, 0));
  p.B = p.A;
  p.segment = 0;
  CHECK(acc.Add(p));
  p.segment = 5;
  CHECK(acc.Add(p));
  p.segment = 9;
  CHECK_FALSE(acc.Add(p));
  p.segment = 0;
  p.A.translation().x() = std::nan("");
  CHECK_FALSE(acc.Add(p));
  CHECK(acc.PairCount() == 2);
  CHECK_THROWS_WITH(KroneckerAccumulator(KroneckerAccumulator::Options{1.5, 4}),
                    Catch::Contains("forgetting"));
}

}  // namespace
}  // namespace handeye::core
