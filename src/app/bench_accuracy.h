#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "handeye/core/synthetic.h"
#include "handeye/vision/peer_solvers.h"

namespace handeye::app {

/// The solutions `handeye-bench` compares, in report order: ours first, then OpenCV 4.6 (in
/// process), ViSP, and the PyPI OpenCV (through scripts/peer_opencv.py).
enum BenchMethod : int {
  kOursTwoStep = 0,     ///< IncrementalEstimator, LinearMethod::kTwoStep (the default)
  kOursJoint,           ///< same accumulator, LinearMethod::kJoint
  kOursRefined,         ///< RefineHandEye from the joint solution, told the scenario's noise
  kOursRefinedDefault,  ///< the same with the default PoseNoise
  kCv46First,           ///< OpenCV 4.6 Tsai; the five methods follow in kOpenCvMethods order
  kVisp = kCv46First + 5,
  kPypiFirst,           ///< PyPI OpenCV Tsai; the five methods follow in kOpenCvMethods order
  kBenchMethodCount = kPypiFirst + 5,
};

/// "two-step", "joint", "refined", "refined (default noise model)", "cv4.6 tsai", ...,
/// "visp", "pypi tsai", ...
std::string BenchMethodName(int method);
/// Whether the method is one of handeyed's own solutions.
bool IsOurs(int method);
/// Whether the method is one of the peers the "best peer" is taken over.
bool IsPeer(int method);

/// One scenario of the protocol: a full ProtocolOptions plus where it sits in the sweeps.
struct BenchScenario {
  std::string label;  ///< e.g. "s=20 deg, n=10, noise x1"
  double spread_deg = 45.0;  ///< gripper angle U(s/9, s)
  int stations = 10;
  double noise_scale = 1.0;
  core::ProtocolOptions protocol;
};

/// The scenario with gripper angle U(s/9, s) degrees, `stations` stations, noise x scale.
BenchScenario MakeBenchScenario(double spread_deg, int stations, double noise_scale);

/// Per-trial errors of one method in one scenario.
struct MethodErrors {
  /// Rotation angle of R_est^T R_true (degrees) and |t_est - t_true| (mm), one per trial;
  /// +infinity where the method gave no usable result (or a non-finite one), so that a
  /// failure ranks worst in the percentiles. Empty when the method did not run (no harness).
  std::vector<double> rot_deg;
  std::vector<double> trans_mm;
  /// NaN, no result, or a rotation error above kFailureRotationDeg: in trials whose motions
  /// are not degenerate, and in degenerate ones.
  int failures = 0;
  int failures_degenerate = 0;
  std::string first_failure;  ///< what the first failure was, for the report
  bool ran() const { return !rot_deg.empty(); }
};

/// A rotation error above this counts as a failure (degrees).
inline constexpr double kFailureRotationDeg = 10.0;

struct ScenarioResult {
  BenchScenario scenario;
  int trials = 0;
  /// Trials whose noise-free motions the solver classifies as anything but MotionCase::kGeneral.
  int degenerate_trials = 0;
  /// Our linear solutions that came back kPartial (counted over all trials).
  int partial_two_step = 0;
  int partial_joint = 0;
  int64_t pairs = 0;           ///< pairs offered to the estimator, over all trials
  int64_t gate_rejected = 0;   ///< of those, refused by the screw-congruence gate
  bool pypi_ran = false;
  std::string pypi_message;    ///< why the harness did not run, when it did not
  std::string pypi_version;
  /// Set when the ViSP workers could not be used and ViSP was solved in process instead.
  std::string visp_note;
  double seconds = 0.0;        ///< wall time of the scenario
  std::array<MethodErrors, kBenchMethodCount> methods;
};

struct AccuracyOptions {
  int trials = 200;
  uint64_t seed = 1;
  /// Harness for the PyPI OpenCV; python empty: not run.
  vision::PeerHarnessOptions pypi;
  /// ViSP in this many child processes (see VispWorkers); 0 solves it in process.
  int visp_workers = 0;
};

/// Runs every method on `options.trials` seeded protocol data sets of the scenario. Trial k
/// uses the same seed in every scenario (common random numbers across the sweeps). The PyPI
/// harness runs in a second thread, one batched call, and ViSP in worker processes (when
/// options.visp_workers > 0), while the other methods run in this thread.
ScenarioResult RunScenario(const BenchScenario& scenario, const AccuracyOptions& options);

/// Median and 95th percentile (linear interpolation between order statistics).
struct Percentiles {
  double median = 0.0;
  double p95 = 0.0;
};
/// NaN for an empty sample; +infinity propagates (failures rank worst).
Percentiles ComputePercentiles(std::vector<double> values);
/// The q-quantile, q in [0, 1], of `values` (sorted in place).
double Quantile(std::vector<double>* values, double q);

}  // namespace handeye::app
