#pragma once

#include <cstdint>
#include <vector>

namespace handeye::app {

/// How `handeye-bench` times one on-line update against OpenCV's batch recomputation.
struct TimingOptions {
  std::vector<int> stations = {10, 30, 100, 300, 1000};
  /// Protocol streams (seeds) per station count, and timed updates per stream.
  int streams = 20;
  int repetitions = 500;
  /// Repetitions of the batch calibrateHandEye call: this many at small N, down to
  /// min_batch_repetitions at 1000 stations (its cost grows as N^2).
  int max_batch_repetitions = 21;
  int min_batch_repetitions = 3;
  uint64_t seed = 1;
};

/// Times at one station count N, microseconds.
struct TimingRow {
  int stations = 0;
  int samples = 0;  ///< timed updates per variant
  /// IncrementalEstimator::AddPair of the newest consecutive pair alone.
  double add_median_us = 0.0;
  /// AddPair plus the full Solve (eigen-decomposition, conditioning, covariance).
  double full_median_us = 0.0;
  double full_p99_us = 0.0;
  /// AddPair plus SolveWarm from the previous full solution.
  double warm_median_us = 0.0;
  double warm_p99_us = 0.0;
  /// Largest rotation difference between the warm and the full solution (degrees), and the
  /// largest translation difference (mm): the warm solve must give the same answer.
  double warm_vs_full_rot_deg = 0.0;
  double warm_vs_full_trans_mm = 0.0;
  /// OpenCV 4.6 calibrateHandEye on all N stations (it forms all N (N - 1) / 2 pairs).
  double tsai_median_us = 0.0;
  double park_median_us = 0.0;
  int batch_repetitions = 0;
};

/// Runs the timing section. Uses the wall clock (std::chrono::steady_clock) around each
/// update; run it on an otherwise idle machine.
std::vector<TimingRow> RunTiming(const TimingOptions& options);

}  // namespace handeye::app
