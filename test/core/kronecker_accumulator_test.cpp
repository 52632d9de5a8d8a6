#include "handeye/core/kronecker_accumulator.h"

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::core {
namespace {

using test::IsMatrixNear;

// Sums of a few hundred O(1) products agree with recomputation to a few ulps of their size.
constexpr double kIncrementalTol = 1e-12;

// Rewrites the trailing FNV-1a checksum, so that only the content checks can catch a forgery.
void Reseal(std::string* image) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i + 8 < image->size(); ++i) {
    h ^= static_cast<unsigned char>((*image)[i]);
    h *= 1099511628211ull;
  }
  std::memcpy(&(*image)[image->size() - 8], &h, sizeof(h));
}

// Byte offsets in a Serialize() image: the header (magic, version, forgetting, max_segments,
// weight, pair count, the 81 doubles of the rotation block, segment count), one segment
// (id, epoch, weight, N_X, N_Y), and the station sums count.
constexpr size_t kHeaderBytes = 4 + 4 + 8 + 4 + 8 + 8 + 81 * 8 + 4;
constexpr size_t kSegmentBytes = 4 + 8 + 8 + 2 * 169 * 8;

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
    const std::string untouched = target.Serialize();
    CHECK_FALSE(target.Deserialize(bad, &error));
    CHECK_THAT(error, Catch::Contains("checksum"));
    CHECK(target.Serialize() == untouched);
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
    // The segment's epoch follows the header and the segment id.
    const int64_t bad_epoch = -1000;
    std::memcpy(&forged[kHeaderBytes + 4], &bad_epoch, sizeof(bad_epoch));
    Reseal(&forged);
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

TEST_CASE("Serialise and restore carries the station sums bit-exactly", "[accumulator][stations]") {
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const double gamma = GENERATE(1.0, 0.97);
  ProtocolOptions po;
  po.setup = setup;
  po.stations = 16;
  std::vector<Station> stations = MakeProtocolDataset(po, 17).stations;
  for (size_t i = 0; i < stations.size(); ++i) stations[i].segment = static_cast<int>(i % 2);
  KroneckerAccumulator::Options o;
  o.forgetting = gamma;
  KroneckerAccumulator acc(o);
  for (size_t i = 0; i < 8; ++i) REQUIRE(acc.AddStation(stations[i], setup));
  const std::string image = acc.Serialize();

  KroneckerAccumulator restored;
  std::string error;
  REQUIRE(restored.Deserialize(image, &error));
  CHECK(restored.Serialize() == image);
  CHECK(restored.StationCount(0) == 4);
  // The restored sums pair later stations exactly as the originals do.
  for (size_t i = 8; i < stations.size(); ++i) {
    REQUIRE(acc.AddStation(stations[i], setup));
    REQUIRE(restored.AddStation(stations[i], setup));
  }
  CHECK(restored.Serialize() == acc.Serialize());
}

TEST_CASE("A corrupted or forged image of station sums is refused", "[accumulator][stations]") {
  const SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, 23);
  KroneckerAccumulator acc;
  for (const Station& s : data.stations) REQUIRE(acc.AddStation(s, data.setup));
  REQUIRE(acc.SegmentCount() == 1);
  const std::string image = acc.Serialize();
  // The first station sums: count, then id, epoch, station count, weight, then matrices.
  const size_t sums_at = kHeaderBytes + kSegmentBytes + 4;
  const size_t count_at = sums_at + 4 + 8;
  const size_t first_matrix_at = count_at + 8 + 8;
  KroneckerAccumulator target;
  const std::string untouched = target.Serialize();
  std::string error;
  std::string bad = image;

  SECTION("a flipped bit in the sums fails the checksum") {
    bad[first_matrix_at + 3] ^= 0x01;
    CHECK_FALSE(target.Deserialize(bad, &error));
    CHECK_THAT(error, Catch::Contains("checksum"));
  }
  SECTION("a station count of zero") {
    const int64_t zero = 0;
    std::memcpy(&bad[count_at], &zero, sizeof(zero));
    Reseal(&bad);
    CHECK_FALSE(target.Deserialize(bad, &error));
    CHECK_THAT(error, Catch::Contains("0 stations"));
  }
  SECTION("a weight above the station count") {
    const double heavy = 1e6;
    std::memcpy(&bad[count_at + 8], &heavy, sizeof(heavy));
    Reseal(&bad);
    CHECK_FALSE(target.Deserialize(bad, &error));
    CHECK_THAT(error, Catch::Contains("weight 1000000"));
  }
  SECTION("a non-finite sum") {
    const double nan = std::nan("");
    std::memcpy(&bad[image.size() - 16], &nan, sizeof(nan));
    Reseal(&bad);
    CHECK_FALSE(target.Deserialize(bad, &error));
    CHECK_THAT(error, Catch::Contains("non-finite value in the station sums"));
  }
  SECTION("an image cut inside the sums") {
    bad = image.substr(0, first_matrix_at + 100) + image.substr(image.size() - 8);
    Reseal(&bad);
    CHECK_FALSE(target.Deserialize(bad, &error));
    CHECK_THAT(error, Catch::Contains("truncated station sums"));
  }
  SECTION("another format version") {
    const uint32_t old_version = 1;
    std::memcpy(&bad[4], &old_version, sizeof(old_version));
    Reseal(&bad);
    CHECK_FALSE(target.Deserialize(bad, &error));
    CHECK_THAT(error, Catch::Contains("unsupported version 1"));
  }
  CHECK(target.Serialize() == untouched);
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
