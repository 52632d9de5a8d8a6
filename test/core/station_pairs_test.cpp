// KroneckerAccumulator::AddStation: all pairs of N stations through per-station sums.

#include <cmath>
#include <limits>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/incremental_estimator.h"
#include "handeye/core/kronecker_accumulator.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::core {
namespace {

using test::IsMatrixNear;
using test::IsometryNear;

// The station sums reorder a sum of O(n^2) terms of size |t|^2 into O(n) prefix sums; with
// metre-scale poses and n <= 40 the rounding stays near 1e-14 of the block norms, so 1e-10
// leaves a wide margin while catching any wrong term (those are O(1) of the norm).
constexpr double kBlockRelTol = 1e-10;
// Solutions from blocks equal to 1e-10 differ by far less than this (rad and m): the blocks'
// conditioning on the protocol data is below 1e3.
constexpr double kSameSolutionTol = 1e-7;

// Blocks in a plain form, for comparing two accumulators or a reference.
struct Blocks {
  Matrix9d rotation = Matrix9d::Zero();
  std::vector<SegmentBlocks> segments;
  double weight = 0.0;
  int64_t pairs = 0;
};

Blocks BlocksOf(const KroneckerAccumulator& acc) {
  return Blocks{acc.RotationBlock(), acc.Segments(), acc.Weight(), acc.PairCount()};
}

void CheckSameBlocks(const Blocks& actual, const Blocks& expected) {
  CHECK(actual.pairs == expected.pairs);
  CHECK(actual.weight == Approx(expected.weight).epsilon(kBlockRelTol));
  CHECK_THAT(actual.rotation,
             IsMatrixNear(expected.rotation, kBlockRelTol * expected.rotation.norm()));
  REQUIRE(actual.segments.size() == expected.segments.size());
  for (size_t k = 0; k < expected.segments.size(); ++k) {
    const SegmentBlocks& a = actual.segments[k];
    const SegmentBlocks& e = expected.segments[k];
    INFO("segment " << e.segment);
    CHECK(a.segment == e.segment);
    CHECK(a.weight == Approx(e.weight).epsilon(kBlockRelTol));
    CHECK_THAT(a.N_X, IsMatrixNear(e.N_X, kBlockRelTol * e.N_X.norm()));
    CHECK_THAT(a.N_Y, IsMatrixNear(e.N_Y, kBlockRelTol * e.N_Y.norm()));
  }
}

// Stations of a protocol (metric) or family (unknown-scale) data set, spread round-robin
// over `segments` scale segments so that the segments' stations interleave.
std::vector<Station> DrawStations(bool known_scale, Setup setup, int count, int segments,
                                  uint64_t seed) {
  std::vector<Station> stations;
  if (known_scale) {
    ProtocolOptions po;
    po.setup = setup;
    po.stations = count;
    stations = MakeProtocolDataset(po, seed).stations;
  } else {
    FamilyOptions fo;
    fo.setup = setup;
    fo.stations = count;
    fo.rot_noise_rad = 0.002;
    fo.trans_noise_m = 0.002;
    fo.camera_unit_m = 0.37;
    stations = MakeFamilyDataset(fo, seed).stations;
  }
  for (size_t i = 0; i < stations.size(); ++i) stations[i].segment = static_cast<int>(i) % segments;
  return stations;
}

// Explicit pairs, in station order: each station with every earlier one of its segment.
KroneckerAccumulator ExplicitPairs(const std::vector<Station>& stations, Setup setup) {
  KroneckerAccumulator acc;
  for (size_t j = 0; j < stations.size(); ++j) {
    for (size_t i = 0; i < j; ++i) {
      if (stations[i].segment == stations[j].segment) {
        REQUIRE(acc.Add(MakePair(setup, stations[i], stations[j])));
      }
    }
  }
  return acc;
}

KroneckerAccumulator ThroughStations(const std::vector<Station>& stations, Setup setup) {
  KroneckerAccumulator acc;
  for (const Station& s : stations) REQUIRE(acc.AddStation(s, setup));
  return acc;
}

// The documented forgetting rule applied pair by pair: station j's pairs are added together
// (everything added earlier decays by gamma^m), the pair (i, j) weighing gamma^(p_j - q_i).
// A pair given to Add decays everything by gamma and weighs 1.
class ForgettingReference {
 public:
  explicit ForgettingReference(double gamma) : gamma_(gamma) {}

  void AddPair(const MotionPair& pair) {
    Decay(1);
    Accumulate(pair, 1.0);
  }

  void AddStation(const Station& station, Setup setup) {
    std::vector<std::pair<MotionPair, double>> pairs;
    for (const Earlier& e : earlier_) {
      if (e.station.segment != station.segment) continue;
      pairs.emplace_back(MakePair(setup, e.station, station),
                         std::pow(gamma_, static_cast<double>(pair_count_ - e.q)));
    }
    Decay(static_cast<int64_t>(pairs.size()));
    for (const auto& [pair, w] : pairs) Accumulate(pair, w);
    earlier_.push_back(Earlier{station, pair_count_});
  }

  Blocks blocks() const {
    Blocks b;
    b.rotation = rotation_;
    b.weight = weight_;
    b.pairs = pair_count_;
    for (const auto& [id, s] : segments_) b.segments.push_back(s);
    return b;
  }

 private:
  struct Earlier {
    Station station;
    int64_t q;  // pair count just after the station was added
  };

  void Decay(int64_t pairs) {
    const double d = std::pow(gamma_, static_cast<double>(pairs));
    pair_count_ += pairs;
    rotation_ *= d;
    weight_ *= d;
    for (auto& [id, s] : segments_) {
      s.N_X *= d;
      s.N_Y *= d;
      s.weight *= d;
    }
  }

  void Accumulate(const MotionPair& pair, double w) {
    KroneckerAccumulator single;
    REQUIRE(single.Add(pair));
    rotation_ += w * single.RotationBlock();
    weight_ += w;
    SegmentBlocks& s = segments_[pair.segment];
    s.segment = pair.segment;
    s.N_X += w * single.Total().N_X;
    s.N_Y += w * single.Total().N_Y;
    s.weight += w;
  }

  double gamma_;
  int64_t pair_count_ = 0;
  double weight_ = 0.0;
  Matrix9d rotation_ = Matrix9d::Zero();
  std::map<int, SegmentBlocks> segments_;
  std::vector<Earlier> earlier_;
};

TEST_CASE("AddStation adds exactly the pairs with every earlier station of its segment",
          "[accumulator][stations]") {
  const int seed = GENERATE(range(0, 8));
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const bool known_scale = GENERATE(true, false);
  const int segments = GENERATE(1, 3);
  INFO("seed " << seed << " setup " << static_cast<int>(setup) << " known_scale " << known_scale
               << " segments " << segments);
  const std::vector<Station> stations =
      DrawStations(known_scale, setup, 30, segments, static_cast<uint64_t>(seed));
  const KroneckerAccumulator by_station = ThroughStations(stations, setup);
  const KroneckerAccumulator by_pair = ExplicitPairs(stations, setup);

  CheckSameBlocks(BlocksOf(by_station), BlocksOf(by_pair));
  // n stations of one segment give n (n - 1) / 2 pairs.
  CHECK(by_station.PairCount() == static_cast<int64_t>(
                                      MakePairs(setup, stations, PairPolicy::kAll).size()));
  for (int s = 0; s < segments; ++s) CHECK(by_station.StationCount(s) == 30 / segments);
  CHECK(by_station.StationCount(segments) == 0);
}

TEST_CASE("A segment's first station opens no pairs and no segment blocks",
          "[accumulator][stations]") {
  const std::vector<Station> stations = DrawStations(true, Setup::kEyeInHand, 2, 1, 5);
  KroneckerAccumulator acc;
  REQUIRE(acc.AddStation(stations[0], Setup::kEyeInHand));
  CHECK(acc.PairCount() == 0);
  CHECK(acc.Weight() == 0.0);
  CHECK(acc.SegmentCount() == 0);
  CHECK(acc.StationCount(0) == 1);
  REQUIRE(acc.AddStation(stations[1], Setup::kEyeInHand));
  CHECK(acc.PairCount() == 1);
  CHECK(acc.SegmentCount() == 1);
}

TEST_CASE("SolveHandEye gives the same X from stations as from explicit pairs",
          "[accumulator][stations][solver]") {
  const int seed = GENERATE(range(0, 6));
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const bool known_scale = GENERATE(true, false);
  const LinearMethod method = GENERATE(LinearMethod::kTwoStep, LinearMethod::kJoint);
  const int segments = known_scale ? 1 : 2;
  const std::vector<Station> stations =
      DrawStations(known_scale, setup, 24, segments, static_cast<uint64_t>(seed));
  SolverOptions so;
  so.known_scale = known_scale;
  so.method = method;
  const HandEyeSolution from_stations = SolveHandEye(ThroughStations(stations, setup), so);
  const HandEyeSolution from_pairs = SolveHandEye(ExplicitPairs(stations, setup), so);
  INFO("seed " << seed << " setup " << static_cast<int>(setup) << " known_scale " << known_scale
               << " " << ToString(method) << ": " << from_pairs.message);
  REQUIRE(from_pairs.status == HandEyeSolution::Status::kFull);
  REQUIRE(from_stations.status == from_pairs.status);
  CHECK_THAT(from_stations.X, IsometryNear(from_pairs.X, kSameSolutionTol, kSameSolutionTol));
  REQUIRE(from_stations.scales.size() == from_pairs.scales.size());
  for (size_t k = 0; k < from_pairs.scales.size(); ++k) {
    CHECK(from_stations.scales[k] == Approx(from_pairs.scales[k]).epsilon(kSameSolutionTol));
  }
}

TEST_CASE("With forgetting the pairs of a station weigh as fresh as their older station",
          "[accumulator][stations][forgetting]") {
  const int seed = GENERATE(range(0, 4));
  const double gamma = GENERATE(1.0, 0.995, 0.9);
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const std::vector<Station> stations =
      DrawStations(true, setup, 24, 2, static_cast<uint64_t>(seed));
  KroneckerAccumulator::Options o;
  o.forgetting = gamma;
  KroneckerAccumulator acc(o);
  ForgettingReference reference(gamma);
  // Pairs given to Add are interleaved: they age everything but never pair with stations.
  const MotionPair extra = MakePair(setup, stations[3], stations[10]);
  for (size_t j = 0; j < stations.size(); ++j) {
    REQUIRE(acc.AddStation(stations[j], setup));
    reference.AddStation(stations[j], setup);
    if (j % 7 == 3) {
      MotionPair p = extra;
      p.segment = static_cast<int>(j % 3);
      REQUIRE(acc.Add(p));
      reference.AddPair(p);
    }
  }
  INFO("seed " << seed << " gamma " << gamma);
  CheckSameBlocks(BlocksOf(acc), reference.blocks());
  CHECK(acc.SegmentCount() == 3);
}

TEST_CASE("A station with non-finite values is refused and changes nothing",
          "[accumulator][stations]") {
  const std::vector<Station> stations = DrawStations(true, Setup::kEyeInHand, 4, 1, 2);
  KroneckerAccumulator acc;
  for (size_t i = 0; i < 3; ++i) REQUIRE(acc.AddStation(stations[i], Setup::kEyeInHand));
  const std::string untouched = acc.Serialize();
  Station bad = stations[3];
  SECTION("a NaN in the hand pose") { bad.T_base_ee.translation().y() = std::nan(""); }
  SECTION("an infinity in the camera pose") {
    bad.T_cam_ref.linear()(1, 2) = std::numeric_limits<double>::infinity();
  }
  CHECK_FALSE(acc.AddStation(bad, Setup::kEyeInHand));
  CHECK(acc.Serialize() == untouched);
  CHECK(acc.StationCount(0) == 3);
}

TEST_CASE("A station beyond the segment limit is refused and changes nothing",
          "[accumulator][stations]") {
  const std::vector<Station> stations = DrawStations(true, Setup::kEyeInHand, 4, 1, 2);
  KroneckerAccumulator::Options o;
  o.max_segments = 2;
  KroneckerAccumulator acc(o);
  SECTION("no room for the station sums of a third segment") {
    for (int s = 0; s < 2; ++s) {
      Station st = stations[0];
      st.segment = s;
      REQUIRE(acc.AddStation(st, Setup::kEyeInHand));
    }
    Station third = stations[1];
    third.segment = 7;
    const std::string untouched = acc.Serialize();
    CHECK_FALSE(acc.AddStation(third, Setup::kEyeInHand));
    CHECK(acc.Serialize() == untouched);
  }
  SECTION("no room for the blocks of a station's pairs") {
    MotionPair p = MakePair(Setup::kEyeInHand, stations[0], stations[1]);
    for (int s : {5, 6}) {
      p.segment = s;
      REQUIRE(acc.Add(p));
    }
    // The first station of segment 0 needs only station sums, the second a block segment.
    REQUIRE(acc.AddStation(stations[0], Setup::kEyeInHand));
    const std::string untouched = acc.Serialize();
    CHECK_FALSE(acc.AddStation(stations[1], Setup::kEyeInHand));
    CHECK(acc.Serialize() == untouched);
  }
}

TEST_CASE("IncrementalEstimator::AddStation counts its pairs as accepted, ungated",
          "[estimator][stations]") {
  const int seed = GENERATE(range(0, 4));
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  std::vector<Station> stations = DrawStations(true, setup, 12, 1, static_cast<uint64_t>(seed));
  // An outlier station the per-pair gate would reject: the camera turned by an extra 30 deg.
  stations[5].T_cam_ref.linear() =
      stations[5].T_cam_ref.linear() * Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitX()).matrix();
  EstimatorOptions eo;
  IncrementalEstimator estimator(eo);
  for (const Station& s : stations) CHECK(estimator.AddStation(s, setup) == GateVerdict::kAccepted);
  CHECK(estimator.counters().accepted == 12 * 11 / 2);
  CHECK(estimator.counters().rejected() == 0);
  CheckSameBlocks(BlocksOf(estimator.accumulator()), BlocksOf(ExplicitPairs(stations, setup)));

  Station bad = stations[0];
  bad.T_cam_ref.translation().x() = std::nan("");
  CHECK(estimator.AddStation(bad, setup) == GateVerdict::kNonFinite);
  // It would have formed a pair with each of the 12 stations.
  CHECK(estimator.counters().non_finite == 12);
  CHECK(estimator.counters().accepted == 12 * 11 / 2);
  estimator.Reset();
  CHECK(estimator.accumulator().StationCount(0) == 0);
}

TEST_CASE("IncrementalEstimator::AddStation reports a station over the segment limit",
          "[estimator][stations]") {
  const std::vector<Station> stations = DrawStations(true, Setup::kEyeInHand, 3, 1, 1);
  EstimatorOptions eo;
  eo.accumulator.max_segments = 1;
  IncrementalEstimator estimator(eo);
  REQUIRE(estimator.AddStation(stations[0], Setup::kEyeInHand) == GateVerdict::kAccepted);
  REQUIRE(estimator.AddStation(stations[1], Setup::kEyeInHand) == GateVerdict::kAccepted);
  Station other = stations[2];
  other.segment = 1;
  CHECK(estimator.AddStation(other, Setup::kEyeInHand) == GateVerdict::kSegmentLimit);
  CHECK(estimator.counters().accepted == 1);
  CHECK(estimator.counters().segment_limit == 0);  // a first station forms no pairs
}

}  // namespace
}  // namespace handeye::core
