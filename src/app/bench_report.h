#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "bench_accuracy.h"
#include "bench_timing.h"

namespace handeye::app {

/// One sweep of the benchmark: which scenarios it visits, in order, at which parameter value.
struct BenchSweep {
  std::string name;       ///< "rotation spread"
  std::string parameter;  ///< "s (deg)"
  std::vector<double> values;
  std::vector<int> scenarios;  ///< indices into BenchRun::scenarios
};

/// Everything one `handeye-bench` run measured.
struct BenchRun {
  std::string command;  ///< the command line, for the report
  int trials = 0;
  uint64_t seed = 0;
  std::string pypi_python;  ///< interpreter given, empty when none
  std::string plot_path;
  std::vector<ScenarioResult> scenarios;  ///< each distinct scenario once
  int protocol_scenario = 0;              ///< the default protocol's index in scenarios
  std::vector<BenchSweep> sweeps;
  std::vector<TimingRow> timing;
  double accuracy_seconds = 0.0;
  double timing_seconds = 0.0;
  /// /proc/loadavg when the timing section started: other processes inflate the times.
  std::string load_before_timing;
  unsigned hardware_threads = 0;
};

/// Medians and 95th percentiles of every method in one scenario, and the best peer.
struct ScenarioSummary {
  std::array<Percentiles, kBenchMethodCount> rot;    ///< degrees
  std::array<Percentiles, kBenchMethodCount> trans;  ///< millimetres
  int best_rot_method = -1;  ///< peer with the smallest median rotation error
  int best_trans_method = -1;
  double best_rot = 0.0;
  double best_trans = 0.0;
};
ScenarioSummary Summarise(const ScenarioResult& result);

/// The benchmark's thresholds (the targets of the README's "Benchmark" table).
inline constexpr double kRefinedMaxRatio = 1.0;        ///< refined vs best peer, every scenario
inline constexpr double kRefinedMaxGeoMean = 0.8;      ///< refined vs best peer, geometric mean
inline constexpr double kLinearMaxRatio = 1.1;         ///< linear vs best peer, every scenario
inline constexpr double kUpdateMaxMedianUs = 10.0;     ///< AddPair + Solve, median
inline constexpr double kWarmAimMedianUs = 3.0;        ///< AddPair + SolveWarm, median (aim)
/// "Constant as stations grow": largest over smallest median across the station counts.
inline constexpr double kMaxGrowthRatio = 1.5;

/// The markdown report.
std::string FormatBenchReport(const BenchRun& run);

}  // namespace handeye::app
