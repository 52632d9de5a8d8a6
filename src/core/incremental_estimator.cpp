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

GateVerdict IncrementalEstimator::AddStation(const Station& station, Setup setup) {
  const int64_t pairs = accumulator_.StationCount(station.segment);
  GateVerdict verdict = GateVerdict::kAccepted;
  if (!station.T_base_ee.matrix().allFinite() || !station.T_cam_ref.matrix().allFinite()) {
    verdict = GateVerdict::kNonFinite;
  } else if (!accumulator_.AddStation(station, setup)) {
    verdict = GateVerdict::kSegmentLimit;
  }
  switch (verdict) {
    case GateVerdict::kAccepted: counters_.accepted += pairs; break;
    case GateVerdict::kNonFinite: counters_.non_finite += pairs; break;
    default: counters_.segment_limit += pairs; break;
  }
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
