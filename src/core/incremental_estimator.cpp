#include "handeye/core/incremental_estimator.h"

namespace handeye::core {

void EstimatorOptions::Validate() const {
  accumulator.Validate();
  gate.Validate();
  solver.Validate();
}

IncrementalEstimator::IncrementalEstimator() : IncrementalEstimator(EstimatorOptions()) {}

IncrementalEstimator::IncrementalEstimator(EstimatorOptions options)
    : options_(options), accumulator_(options.accumulator) {
  options_.Validate();
}

GateVerdict IncrementalEstimator::AddPair(const MotionPair& pair) {
  GateVerdict verdict = GateVerdict::kAccepted;
  if (!pair.A.matrix().allFinite() || !pair.B.matrix().allFinite()) {
    verdict = GateVerdict::kNonFinite;
  } else if (options_.gate_enabled) {
    verdict = CheckScrewCongruence(pair, options_.solver.known_scale, options_.gate);
  }
  if (verdict == GateVerdict::kAccepted && !accumulator_.Add(pair)) {
    verdict = GateVerdict::kSegmentLimit;
  }
  counters_.Count(verdict);
  return verdict;
}

HandEyeSolution IncrementalEstimator::Solve() const {
  return SolveHandEye(accumulator_, options_.solver);
}

HandEyeSolution IncrementalEstimator::SolveWarm(const HandEyeSolution& previous) const {
  return SolveHandEyeWarm(accumulator_, options_.solver, previous);
}

void IncrementalEstimator::Reset() {
  accumulator_.Reset();
  counters_ = GateCounters();
}

}  // namespace handeye::core
