#include "bench_accuracy.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <thread>
#include <utility>

#include "bench_workers.h"
#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/incremental_estimator.h"
#include "handeye/core/kronecker_accumulator.h"
#include "handeye/core/lie.h"
#include "handeye/core/motion.h"
#include "handeye/core/refinement.h"

namespace handeye::app {
namespace {

constexpr double kDegPerRad = 180.0 / M_PI;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Trial k of run seed s: a SplitMix64 finaliser of both, so neighbouring trials and seeds
// give unrelated streams.
uint64_t TrialSeed(uint64_t seed, int trial) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(trial) + 1;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// Whether the noise-free motions of a trial are degenerate in the sense of the paper's
// Table 1 (no rotation, or every rotation about one axis): the solver's classification of
// the exact pairs, where the noise floor of its thresholds is zero.
bool IsDegenerate(const core::SyntheticDataset& data) {
  core::KroneckerAccumulator accumulator;
  for (const core::MotionPair& pair :
       core::MakePairs(data.setup, data.truth, core::PairPolicy::kAll)) {
    accumulator.Add(pair);
  }
  const core::HandEyeSolution exact = core::SolveHandEye(accumulator, core::SolverOptions());
  return exact.observability.motion_case != core::MotionCase::kGeneral;
}

core::PoseNoise ScenarioNoise(const core::ProtocolOptions& p) {
  core::PoseNoise noise;
  noise.robot_rot_rad = p.noise_scale * p.robot_rot_noise_rad;
  noise.robot_trans_m = p.noise_scale * p.robot_trans_noise_m;
  noise.camera_rot_rad = p.noise_scale * p.camera_rot_noise_rad;
  noise.camera_trans_m = p.noise_scale * p.camera_trans_noise_m;
  return noise;
}

// Files one trial's outcome of one method: its errors, or +infinity and a failure.
void Record(MethodErrors* errors, bool usable, const Eigen::Isometry3d& X,
            const Eigen::Isometry3d& truth, bool degenerate, const std::string& message) {
  double rot = kInf;
  double trans = kInf;
  std::string why = message;
  if (usable && X.matrix().allFinite()) {
    rot = core::RotationAngle(X.linear().transpose() * truth.linear()) * kDegPerRad;
    trans = (X.translation() - truth.translation()).norm() * 1000.0;
    if (!std::isfinite(rot) || !std::isfinite(trans)) {
      rot = trans = kInf;
      why = "non-finite error";
    } else if (rot > kFailureRotationDeg) {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "rotation error %.1f deg", rot);
      why = buf;
    } else {
      why.clear();
    }
  } else if (usable) {
    why = "non-finite result";
  } else if (why.empty()) {
    why = "no result";
  }
  errors->rot_deg.push_back(rot);
  errors->trans_mm.push_back(trans);
  if (why.empty()) return;
  (degenerate ? errors->failures_degenerate : errors->failures) += 1;
  if (errors->first_failure.empty()) errors->first_failure = why;
}

int OpenCvIndex(vision::PeerMethod method) {
  for (size_t k = 0; k < vision::kOpenCvMethods.size(); ++k) {
    if (vision::kOpenCvMethods[k] == method) return static_cast<int>(k);
  }
  return -1;
}

}  // namespace

std::string BenchMethodName(int method) {
  switch (method) {
    case kOursTwoStep: return "two-step";
    case kOursJoint: return "joint";
    case kOursRefined: return "refined";
    case kOursRefinedDefault: return "refined (default noise model)";
    case kVisp: return "visp";
    default: break;
  }
  if (method >= kCv46First && method < kCv46First + 5) {
    return std::string("cv4.6 ") + vision::ToString(vision::kOpenCvMethods[method - kCv46First]);
  }
  if (method >= kPypiFirst && method < kPypiFirst + 5) {
    return std::string("pypi ") + vision::ToString(vision::kOpenCvMethods[method - kPypiFirst]);
  }
  throw std::out_of_range("BenchMethodName: no method " + std::to_string(method));
}

bool IsOurs(int method) { return method >= kOursTwoStep && method <= kOursRefinedDefault; }
bool IsPeer(int method) { return method >= kCv46First && method < kBenchMethodCount; }

BenchScenario MakeBenchScenario(double spread_deg, int stations, double noise_scale) {
  BenchScenario s;
  s.spread_deg = spread_deg;
  s.stations = stations;
  s.noise_scale = noise_scale;
  s.protocol.stations = stations;
  s.protocol.gripper_min_angle_rad = spread_deg / 9.0 / kDegPerRad;
  s.protocol.gripper_max_angle_rad = spread_deg / kDegPerRad;
  s.protocol.noise_scale = noise_scale;
  char buf[96];
  std::snprintf(buf, sizeof(buf), "s=%g deg, n=%d, noise x%g", spread_deg, stations, noise_scale);
  s.label = buf;
  return s;
}

double Quantile(std::vector<double>* values, double q) {
  if (values->empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values->begin(), values->end());
  const double h = q * static_cast<double>(values->size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(h));
  const double frac = h - static_cast<double>(lo);
  if (frac == 0.0 || lo + 1 >= values->size()) return (*values)[lo];
  const double a = (*values)[lo];
  const double b = (*values)[lo + 1];
  if (std::isinf(b)) return kInf;
  return a + frac * (b - a);
}

Percentiles ComputePercentiles(std::vector<double> values) {
  for (double& v : values) {
    if (std::isnan(v)) v = kInf;
  }
  Percentiles p;
  p.median = Quantile(&values, 0.5);
  p.p95 = Quantile(&values, 0.95);
  return p;
}

ScenarioResult RunScenario(const BenchScenario& scenario, const AccuracyOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  ScenarioResult result;
  result.scenario = scenario;
  result.trials = options.trials;

  std::vector<core::SyntheticDataset> datasets;
  datasets.reserve(static_cast<size_t>(options.trials));
  std::vector<vision::PeerTrial> peer_trials;
  for (int k = 0; k < options.trials; ++k) {
    datasets.push_back(core::MakeProtocolDataset(scenario.protocol, TrialSeed(options.seed, k)));
    vision::PeerTrial trial;
    trial.id = "t" + std::to_string(k);
    trial.setup = datasets.back().setup;
    trial.stations = datasets.back().stations;
    peer_trials.push_back(std::move(trial));
  }

  // The harness is a separate process: it runs beside the in-process solvers.
  vision::PeerHarnessRun pypi;
  std::thread pypi_thread;
  if (!options.pypi.python.empty()) {
    pypi_thread = std::thread([&] { pypi = vision::RunPeerHarness(options.pypi, peer_trials); });
  } else {
    pypi.message = "no Python interpreter given";
  }

  VispWorkers visp_workers;
  bool visp_in_workers = false;
  if (options.visp_workers > 0) {
    std::string error;
    visp_in_workers = visp_workers.Start(peer_trials, options.visp_workers, &error);
    if (!visp_in_workers) result.visp_note = "ViSP workers unavailable (" + error + "), solved in process";
  }

  const core::PoseNoise told_noise = ScenarioNoise(scenario.protocol);
  std::vector<bool> degenerate(static_cast<size_t>(options.trials), false);
  for (int k = 0; k < options.trials; ++k) {
    const core::SyntheticDataset& data = datasets[static_cast<size_t>(k)];
    const bool degen = IsDegenerate(data);
    degenerate[static_cast<size_t>(k)] = degen;
    result.degenerate_trials += degen ? 1 : 0;

    core::IncrementalEstimator estimator;
    for (const core::MotionPair& pair :
         core::MakePairs(data.setup, data.stations, core::PairPolicy::kAll)) {
      estimator.AddPair(pair);
    }
    result.pairs += estimator.counters().accepted + estimator.counters().rejected();
    result.gate_rejected += estimator.counters().rejected();

    core::SolverOptions two_step_options = estimator.options().solver;
    two_step_options.method = core::LinearMethod::kTwoStep;
    const core::HandEyeSolution two_step =
        core::SolveHandEye(estimator.accumulator(), two_step_options);
    core::SolverOptions joint_options = estimator.options().solver;
    joint_options.method = core::LinearMethod::kJoint;
    const core::HandEyeSolution joint = core::SolveHandEye(estimator.accumulator(), joint_options);
    using Status = core::HandEyeSolution::Status;
    result.partial_two_step += two_step.status == Status::kPartial ? 1 : 0;
    result.partial_joint += joint.status == Status::kPartial ? 1 : 0;
    Record(&result.methods[kOursTwoStep], two_step.usable(), two_step.X, data.X, degen,
           two_step.message);
    Record(&result.methods[kOursJoint], joint.usable(), joint.X, data.X, degen, joint.message);

    // The refinement starts from the joint solution, the two-step one if only that exists.
    const core::HandEyeSolution& seed_solution = joint.usable() ? joint : two_step;
    for (const int method : {static_cast<int>(kOursRefined), static_cast<int>(kOursRefinedDefault)}) {
      if (!seed_solution.usable()) {
        Record(&result.methods[method], false, data.X, data.X, degen, "no linear seed");
        continue;
      }
      core::RefinementOptions refine_options;
      if (method == kOursRefined) refine_options.noise = told_noise;
      const core::RefinementResult refined =
          core::RefineHandEye(data.stations, data.setup, seed_solution.X, {}, refine_options);
      Record(&result.methods[method], refined.usable(), refined.X, data.X, degen,
             refined.message);
    }

    for (size_t m = 0; m < vision::kOpenCvMethods.size(); ++m) {
      const vision::PeerResult peer =
          vision::SolveWithPeer(vision::kOpenCvMethods[m], data.setup, data.stations);
      Record(&result.methods[kCv46First + static_cast<int>(m)], peer.ok, peer.X, data.X, degen,
             peer.message);
    }
  }

  std::vector<vision::PeerResult> visp;
  if (visp_in_workers) {
    std::string error;
    if (!visp_workers.Finish(&visp, &error)) {
      visp.clear();
      result.visp_note = "ViSP workers failed (" + error + "), solved in process";
    }
  }
  if (visp.empty()) {
    for (const core::SyntheticDataset& data : datasets) {
      visp.push_back(vision::SolveWithPeer(vision::PeerMethod::kVisp, data.setup, data.stations));
    }
  }
  for (int k = 0; k < options.trials; ++k) {
    const vision::PeerResult& r = visp[static_cast<size_t>(k)];
    Record(&result.methods[kVisp], r.ok, r.X, datasets[static_cast<size_t>(k)].X,
           degenerate[static_cast<size_t>(k)], r.message);
  }

  if (pypi_thread.joinable()) pypi_thread.join();
  result.pypi_version = pypi.output.version;
  if (pypi.ok) {
    // Each (trial, method) gets exactly one slot; one the harness did not report is a failure.
    std::vector<std::array<const vision::PeerResult*, 5>> by_trial(
        static_cast<size_t>(options.trials));
    for (auto& slots : by_trial) slots.fill(nullptr);
    for (const vision::PeerTrialResult& line : pypi.output.results) {
      const int m = OpenCvIndex(line.method);
      if (line.trial_id.size() < 2 || line.trial_id[0] != 't' || m < 0) continue;
      const int k = std::atoi(line.trial_id.c_str() + 1);
      if (k < 0 || k >= options.trials) continue;
      by_trial[static_cast<size_t>(k)][static_cast<size_t>(m)] = &line.result;
    }
    for (int k = 0; k < options.trials; ++k) {
      const core::SyntheticDataset& data = datasets[static_cast<size_t>(k)];
      for (int m = 0; m < 5; ++m) {
        const vision::PeerResult* peer = by_trial[static_cast<size_t>(k)][static_cast<size_t>(m)];
        Record(&result.methods[kPypiFirst + m], peer != nullptr && peer->ok,
               peer != nullptr ? peer->X : data.X, data.X, degenerate[static_cast<size_t>(k)],
               peer != nullptr ? peer->message : "missing from the harness output");
      }
    }
    result.pypi_ran = true;
  } else {
    result.pypi_message = pypi.message;
  }
  result.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace handeye::app
