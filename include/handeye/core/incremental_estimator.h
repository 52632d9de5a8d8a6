#pragma once

#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/kronecker_accumulator.h"
#include "handeye/core/screw_gate.h"

namespace handeye::core {

struct EstimatorOptions {
  KroneckerAccumulator::Options accumulator;
  ScrewGateOptions gate;
  bool gate_enabled = true;
  SolverOptions solver;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// The on-line estimator: screw-congruence gate in front of the Kronecker accumulator, with
/// the solvers behind it. AddPair is O(1) in time and memory; AddStation pairs a station with
/// every earlier station of its segment, also in O(1) (KroneckerAccumulator::AddStation);
/// Solve is a fixed-size eigen-decomposition whatever the number of pairs.
class IncrementalEstimator {
 public:
  IncrementalEstimator();
  explicit IncrementalEstimator(EstimatorOptions options);

  /// Gates and accumulates one pair; returns the verdict (counted in counters()).
  GateVerdict AddPair(const MotionPair& pair);
  /// Accumulates the pairs (i, station) with every earlier station i of station.segment added
  /// here, with hand poses by `setup` (the same for all stations of a segment). The per-pair
  /// screw gate does not run: its pairs are never formed, so station-level screening (an
  /// outlier station named and left out upstream) replaces it. Counters count
  /// pairs: the m pairs formed count as accepted; a refused station counts the m pairs it
  /// would have formed as non-finite (kNonFinite) or over the segment limit (kSegmentLimit).
  /// Returns kAccepted, kNonFinite or kSegmentLimit.
  GateVerdict AddStation(const Station& station, Setup setup);
  /// Full solve with conditioning, covariance and the Table 1 classification.
  HandEyeSolution Solve() const;
  /// Warm-started hot-path solve from a previous full solution (see SolveHandEyeWarm).
  HandEyeSolution SolveWarm(const HandEyeSolution& previous) const;
  void Reset();

  const GateCounters& counters() const { return counters_; }
  const KroneckerAccumulator& accumulator() const { return accumulator_; }
  KroneckerAccumulator& mutable_accumulator() { return accumulator_; }
  const EstimatorOptions& options() const { return options_; }

 private:
  EstimatorOptions options_;
  KroneckerAccumulator accumulator_;
  GateCounters counters_;
};

}  // namespace handeye::core
