#include "bench_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include <opencv2/core/version.hpp>

namespace handeye::app {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string Format(const char* format, double v) {
  if (std::isnan(v)) return "n/a";
  if (std::isinf(v)) return "inf";
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, v);
  return buf;
}

// Errors with three significant digits.
std::string Err(double v) { return Format("%.3g", v); }
std::string Ratio(double v) { return Format("%.2f", v); }
std::string Us(double v) { return Format("%.2f", v); }

double SafeRatio(double a, double b) {
  if (std::isnan(a) || std::isnan(b) || !(b > 0.0)) return kNaN;
  return a / b;
}

// Geometric mean of positive ratios; infinite when one is, NaN when one is undefined.
double GeometricMean(const std::vector<double>& ratios) {
  if (ratios.empty()) return kNaN;
  double log_sum = 0.0;
  for (const double r : ratios) {
    if (std::isnan(r) || !(r > 0.0)) return kNaN;
    if (std::isinf(r)) return r;
    log_sum += std::log(r);
  }
  return std::exp(log_sum / static_cast<double>(ratios.size()));
}

std::string Verdict(bool met) { return met ? "MET" : "NOT MET"; }

// The methods that ran in at least one scenario, in report order.
std::vector<int> ShownMethods(const BenchRun& run) {
  std::vector<int> methods;
  for (int m = 0; m < kBenchMethodCount; ++m) {
    for (const ScenarioResult& s : run.scenarios) {
      if (s.methods[static_cast<size_t>(m)].ran()) {
        methods.push_back(m);
        break;
      }
    }
  }
  return methods;
}

std::string ShortName(int method) {
  return method == kOursRefinedDefault ? "refined (default noise)" : BenchMethodName(method);
}

void ErrorTable(std::ostream& os, const BenchRun& run, const BenchSweep& sweep,
                const std::vector<ScenarioSummary>& summaries, bool rotation) {
  const std::vector<int> methods = ShownMethods(run);
  os << "| " << sweep.parameter << " |";
  for (const int m : methods) os << ' ' << ShortName(m) << " |";
  os << "\n|---|";
  for (size_t k = 0; k < methods.size(); ++k) os << "---|";
  os << '\n';
  for (size_t k = 0; k < sweep.scenarios.size(); ++k) {
    const ScenarioSummary& s = summaries[static_cast<size_t>(sweep.scenarios[k])];
    os << "| " << Format("%g", sweep.values[k]) << " |";
    const int best = rotation ? s.best_rot_method : s.best_trans_method;
    for (const int m : methods) {
      const Percentiles& p = rotation ? s.rot[static_cast<size_t>(m)] : s.trans[static_cast<size_t>(m)];
      const bool bold = m == best || m == kOursRefined;
      os << ' ' << (bold ? "**" : "") << Err(p.median) << (bold ? "**" : "") << " / " << Err(p.p95)
         << " |";
    }
    os << '\n';
  }
}

struct ScenarioVerdict {
  double refined_rot = kNaN, refined_trans = kNaN;
  double two_step_rot = kNaN, two_step_trans = kNaN;
  double joint_rot = kNaN, joint_trans = kNaN;
  bool refined_ok = false, two_step_ok = false, joint_ok = false;
  int ours_failures = 0;  // non-degenerate trials, over our four solutions
  int peer_failures = 0;
};

bool AtMost(double ratio, double limit) { return !std::isnan(ratio) && ratio <= limit; }

ScenarioVerdict Judge(const ScenarioResult& result, const ScenarioSummary& s) {
  ScenarioVerdict v;
  v.refined_rot = SafeRatio(s.rot[kOursRefined].median, s.best_rot);
  v.refined_trans = SafeRatio(s.trans[kOursRefined].median, s.best_trans);
  v.two_step_rot = SafeRatio(s.rot[kOursTwoStep].median, s.best_rot);
  v.two_step_trans = SafeRatio(s.trans[kOursTwoStep].median, s.best_trans);
  v.joint_rot = SafeRatio(s.rot[kOursJoint].median, s.best_rot);
  v.joint_trans = SafeRatio(s.trans[kOursJoint].median, s.best_trans);
  v.refined_ok = AtMost(v.refined_rot, kRefinedMaxRatio) && AtMost(v.refined_trans, kRefinedMaxRatio);
  v.two_step_ok = AtMost(v.two_step_rot, kLinearMaxRatio) && AtMost(v.two_step_trans, kLinearMaxRatio);
  v.joint_ok = AtMost(v.joint_rot, kLinearMaxRatio) && AtMost(v.joint_trans, kLinearMaxRatio);
  for (int m = 0; m < kBenchMethodCount; ++m) {
    const int f = result.methods[static_cast<size_t>(m)].failures;
    (IsOurs(m) ? v.ours_failures : v.peer_failures) += f;
  }
  return v;
}

// "worst 1.23 at <label>" over the scenarios for one ratio.
struct Worst {
  double ratio = -1.0;
  std::string label;
  int above = 0;  // scenarios above the limit
};

Worst WorstOf(const BenchRun& run, const std::vector<ScenarioVerdict>& verdicts,
              double ScenarioVerdict::*field, double limit) {
  Worst w;
  for (size_t k = 0; k < verdicts.size(); ++k) {
    const double r = verdicts[k].*field;
    const double key = std::isnan(r) ? std::numeric_limits<double>::infinity() : r;
    if (key > w.ratio) {
      w.ratio = key;
      w.label = run.scenarios[k].scenario.label;
    }
    if (!AtMost(r, limit)) ++w.above;
  }
  return w;
}

std::vector<double> Column(const std::vector<ScenarioVerdict>& verdicts,
                           double ScenarioVerdict::*field) {
  std::vector<double> out;
  for (const ScenarioVerdict& v : verdicts) out.push_back(v.*field);
  return out;
}

std::string SweepsOf(const BenchRun& run, int scenario) {
  std::string names;
  for (const BenchSweep& sweep : run.sweeps) {
    if (std::find(sweep.scenarios.begin(), sweep.scenarios.end(), scenario) != sweep.scenarios.end()) {
      if (!names.empty()) names += ", ";
      names += sweep.name;
    }
  }
  return names;
}

}  // namespace

ScenarioSummary Summarise(const ScenarioResult& result) {
  ScenarioSummary s;
  s.best_rot = s.best_trans = kNaN;
  for (int m = 0; m < kBenchMethodCount; ++m) {
    const MethodErrors& e = result.methods[static_cast<size_t>(m)];
    s.rot[static_cast<size_t>(m)] = e.ran() ? ComputePercentiles(e.rot_deg) : Percentiles{kNaN, kNaN};
    s.trans[static_cast<size_t>(m)] =
        e.ran() ? ComputePercentiles(e.trans_mm) : Percentiles{kNaN, kNaN};
    if (!IsPeer(m) || !e.ran()) continue;
    const double r = s.rot[static_cast<size_t>(m)].median;
    const double t = s.trans[static_cast<size_t>(m)].median;
    if (s.best_rot_method < 0 || r < s.best_rot) {
      s.best_rot = r;
      s.best_rot_method = m;
    }
    if (s.best_trans_method < 0 || t < s.best_trans) {
      s.best_trans = t;
      s.best_trans_method = m;
    }
  }
  return s;
}

std::string FormatBenchReport(const BenchRun& run) {
  std::vector<ScenarioSummary> summaries;
  std::vector<ScenarioVerdict> verdicts;
  for (const ScenarioResult& r : run.scenarios) {
    summaries.push_back(Summarise(r));
    verdicts.push_back(Judge(r, summaries.back()));
  }
  const ScenarioResult& protocol = run.scenarios[static_cast<size_t>(run.protocol_scenario)];
  bool pypi_everywhere = true;
  std::string pypi_message, pypi_version;
  for (const ScenarioResult& r : run.scenarios) {
    if (!r.pypi_ran) {
      pypi_everywhere = false;
      if (pypi_message.empty()) pypi_message = r.pypi_message;
    } else if (pypi_version.empty()) {
      pypi_version = r.pypi_version;
    }
  }

  std::ostringstream os;
  os << "# handeye-bench\n\n";
  os << "Command: `" << run.command << "`  \n";
  os << "Trials per scenario: " << run.trials << ", seed " << run.seed << "; OpenCV in process "
     << CV_VERSION << " (Debian), PyPI OpenCV "
     << (pypi_version.empty() ? std::string("not run") : pypi_version) << "; plot `"
     << run.plot_path << "`.  \n";
  os << "Wall time: accuracy " << Format("%.0f", run.accuracy_seconds) << " s, timing "
     << Format("%.0f", run.timing_seconds) << " s.\n\n";
  for (const ScenarioResult& r : run.scenarios) {
    if (!r.visp_note.empty()) os << "Note (" << r.scenario.label << "): " << r.visp_note << ".\n\n";
  }
  if (!pypi_everywhere) {
    os << "**PyPI OpenCV harness unavailable: " << pypi_message
       << ". The peers are OpenCV 4.6 and ViSP only (run scripts/bench_env.sh to add it).**\n\n";
  }

  os << "## Protocol\n\n"
     << "OpenCV's calibrateHandEye regression protocol, eye-in-hand: per trial 10 stations, all "
        "N (N - 1) / 2 pairs; gripper rotation U(5, 45) deg with a random sign about a "
        "U(-1, 1)^3 axis (normalised), translation components +-U(0.5, 1.5) m; X rotation "
        "U(10, 50) deg, translation +-U(0.05, 0.5) m; target in base rotation U(5, 85) deg, "
        "translation +-U(0.5, 3.5) m; Gaussian noise on each Rodrigues component and each "
        "translation component: camera 0.002 rad and 5 mm, robot 0.001 rad and 1 mm.\n\n"
     << "Sweeps, each around that protocol (one parameter changed at a time):\n\n"
     << "- rotation spread s in {2, 5, 10, 20, 45, 90} deg: the gripper angle is drawn from "
        "U(s/9, s), so s = 45 is the protocol's U(5, 45);\n"
     << "- station count n in {3, 5, 10, 20, 30, 100}, all pairs (4950 pairs at n = 100);\n"
     << "- noise x{0.25, 0.5, 1, 2, 4}: all four sigmas multiplied.\n\n"
     << "Trial k uses the same seed in every scenario (common random numbers), so the protocol "
        "scenario (s = 45, n = 10, x1) is one computation shared by the three sweeps; "
     << run.scenarios.size() << " distinct scenarios.\n\n"
     << "Solutions compared, all on the same noisy stations:\n\n"
     << "- **two-step**, **joint**: the IncrementalEstimator with default options (screw "
        "gate on) fed all pairs, solved with LinearMethod::kTwoStep (the paper's) and "
        "kJoint (the default of SolverOptions).\n"
     << "- **refined**: RefineHandEye seeded by the joint solution, default RefinementOptions "
        "except that it is told the scenario's noise (the protocol's four sigmas times the "
        "noise scale). **refined (default noise)**: the same with the default PoseNoise "
        "(equal to the protocol's at x1, so the two rows differ only in the noise sweep).\n"
     << "- **cv4.6 ...**: cv::calibrateHandEye of Debian's OpenCV " << CV_VERSION
     << " in process (vision::SolveWithPeer); **visp**: vpHandEyeCalibration::calibrate; "
        "**pypi ...**: the current PyPI OpenCV (opencv-python-headless) through "
        "scripts/peer_opencv.py, one batched call per scenario. Every peer takes the "
        "absolute poses and forms all N (N - 1) / 2 pairs itself (OpenCV's "
        "calibration_handeye.cpp loops over i < j in all five methods, ViSP likewise).\n\n"
     << "Errors: rotation angle of R_est^T R_true (deg), |t_est - t_true| (mm). A failure is a "
        "missing or non-finite result or a rotation error above "
     << Format("%g", kFailureRotationDeg)
     << " deg; a trial without a usable result counts as an infinite error in the "
        "percentiles. A trial is degenerate when the solver classifies its noise-free pairs as "
        "anything but general motion (Table 1 of the paper). Best peer: per scenario, the "
        "smallest median over the five OpenCV methods in both versions and ViSP, separately "
        "for rotation and translation.\n\n";

  for (const BenchSweep& sweep : run.sweeps) {
    os << "## Sweep: " << sweep.name << "\n\n";
    os << "Rotation error (deg), median / p95; bold: refined and the best peer.\n\n";
    ErrorTable(os, run, sweep, summaries, true);
    os << "\nTranslation error (mm), median / p95; bold: refined and the best peer.\n\n";
    ErrorTable(os, run, sweep, summaries, false);
    os << '\n';
  }

  os << "## Summary per scenario\n\n"
     << "Ratios are our median over the best peer's median (rotation, translation).\n\n"
     << "| scenario | sweeps | best peer rot / trans | refined rot | refined trans | two-step rot "
        "| two-step trans | joint rot | joint trans | refined <= 1 | two-step <= 1.1 | joint <= "
        "1.1 | failures ours / peers | degenerate | gate rejected | partial 2-step / joint |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (size_t k = 0; k < run.scenarios.size(); ++k) {
    const ScenarioResult& r = run.scenarios[k];
    const ScenarioSummary& s = summaries[k];
    const ScenarioVerdict& v = verdicts[k];
    os << "| " << r.scenario.label << " | " << SweepsOf(run, static_cast<int>(k)) << " | "
       << (s.best_rot_method >= 0 ? BenchMethodName(s.best_rot_method) : "n/a") << " / "
       << (s.best_trans_method >= 0 ? BenchMethodName(s.best_trans_method) : "n/a") << " | "
       << Ratio(v.refined_rot) << " | " << Ratio(v.refined_trans) << " | " << Ratio(v.two_step_rot)
       << " | " << Ratio(v.two_step_trans) << " | " << Ratio(v.joint_rot) << " | "
       << Ratio(v.joint_trans) << " | " << (v.refined_ok ? "pass" : "**FAIL**") << " | "
       << (v.two_step_ok ? "pass" : "**FAIL**") << " | " << (v.joint_ok ? "pass" : "FAIL")
       << " | " << v.ours_failures << " / " << v.peer_failures << " | " << r.degenerate_trials
       << " | " << r.gate_rejected << " of " << r.pairs << " | " << r.partial_two_step << " / "
       << r.partial_joint << " |\n";
  }
  const double geo_refined_rot = GeometricMean(Column(verdicts, &ScenarioVerdict::refined_rot));
  const double geo_refined_trans = GeometricMean(Column(verdicts, &ScenarioVerdict::refined_trans));
  const double geo_two_rot = GeometricMean(Column(verdicts, &ScenarioVerdict::two_step_rot));
  const double geo_two_trans = GeometricMean(Column(verdicts, &ScenarioVerdict::two_step_trans));
  const double geo_joint_rot = GeometricMean(Column(verdicts, &ScenarioVerdict::joint_rot));
  const double geo_joint_trans = GeometricMean(Column(verdicts, &ScenarioVerdict::joint_trans));
  os << "| **geometric mean** | all " << run.scenarios.size() << " | | "
     << Ratio(geo_refined_rot) << " | " << Ratio(geo_refined_trans) << " | " << Ratio(geo_two_rot)
     << " | " << Ratio(geo_two_trans) << " | " << Ratio(geo_joint_rot) << " | "
     << Ratio(geo_joint_trans) << " | | | | | | | |\n\n";

  // Failures per method, non-degenerate trials (degenerate ones in parentheses when any).
  os << "## Failures\n\nPer method and scenario: failures in non-degenerate trials (+ in "
        "degenerate trials, when any), out of "
     << run.trials << " trials.\n\n| scenario |";
  const std::vector<int> methods = ShownMethods(run);
  for (const int m : methods) os << ' ' << ShortName(m) << " |";
  os << "\n|---|";
  for (size_t k = 0; k < methods.size(); ++k) os << "---|";
  os << '\n';
  std::vector<int> failed_total(kBenchMethodCount, 0);
  std::vector<std::string> failed_first(kBenchMethodCount);
  for (const ScenarioResult& r : run.scenarios) {
    os << "| " << r.scenario.label << " |";
    for (const int m : methods) {
      const MethodErrors& e = r.methods[static_cast<size_t>(m)];
      if (!e.ran()) {
        os << " n/a |";
        continue;
      }
      os << ' ' << e.failures;
      if (e.failures_degenerate > 0) os << " (+" << e.failures_degenerate << ")";
      os << " |";
      failed_total[static_cast<size_t>(m)] += e.failures + e.failures_degenerate;
      if (failed_first[static_cast<size_t>(m)].empty() && !e.first_failure.empty()) {
        failed_first[static_cast<size_t>(m)] = r.scenario.label + ": " + e.first_failure;
      }
    }
    os << '\n';
  }
  bool any_failure = false;
  for (const int m : methods) {
    if (failed_total[static_cast<size_t>(m)] == 0) continue;
    if (!any_failure) os << "\nWhat the first failure of each method was:\n\n";
    any_failure = true;
    os << "- " << BenchMethodName(m) << " (" << failed_total[static_cast<size_t>(m)]
       << " in all): " << failed_first[static_cast<size_t>(m)] << '\n';
  }
  os << '\n';

  // Timing.
  os << "## Timing: one on-line update vs batch recomputation\n\n"
     << "A stream of protocol stations; the update at N is IncrementalEstimator::AddPair of "
        "the newest consecutive pair (N-1, N), gate included, plus Solve (full two-step: "
        "9x9 eigen-decomposition, Table 1 classification, conditioning, covariance) or SolveWarm "
        "(two inverse-iteration steps from the previous full solution). steady_clock around "
        "each update; the estimator is copied from its state after N - 1 stations before each "
        "timed update (not timed); rounds visit every N in turn, so that load from other "
        "processes falls on all N alike. The batch columns are OpenCV "
     << CV_VERSION
     << " calibrateHandEye (in process, through SolveWithPeer) on all N stations, which forms "
        "all N (N - 1) / 2 pairs: the cost of recomputing from scratch when a station "
        "arrives. Times in microseconds. Load average (1, 5, 15 min) when the timing started: "
     << (run.load_before_timing.empty() ? std::string("unknown") : run.load_before_timing)
     << " on " << run.hardware_threads << " hardware threads.\n\n"
     << "| N | updates timed | AddPair median | update+Solve median | p99 | update+SolveWarm "
        "median | p99 | warm vs full (deg / mm) | Tsai batch median | Park batch median | batch "
        "reps |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
  double full_min = std::numeric_limits<double>::infinity(), full_max = 0.0;
  double warm_min = full_min, warm_max = 0.0;
  for (const TimingRow& t : run.timing) {
    os << "| " << t.stations << " | " << t.samples << " | " << Us(t.add_median_us) << " | "
       << Us(t.full_median_us) << " | " << Us(t.full_p99_us) << " | " << Us(t.warm_median_us)
       << " | " << Us(t.warm_p99_us) << " | " << Format("%.1e", t.warm_vs_full_rot_deg) << " / "
       << Format("%.1e", t.warm_vs_full_trans_mm) << " | " << Format("%.0f", t.tsai_median_us)
       << " | " << Format("%.0f", t.park_median_us) << " | " << t.batch_repetitions << " |\n";
    full_min = std::min(full_min, t.full_median_us);
    full_max = std::max(full_max, t.full_median_us);
    warm_min = std::min(warm_min, t.warm_median_us);
    warm_max = std::max(warm_max, t.warm_median_us);
  }
  os << '\n';

  // Targets.
  const Worst refined_rot = WorstOf(run, verdicts, &ScenarioVerdict::refined_rot, kRefinedMaxRatio);
  const Worst refined_trans =
      WorstOf(run, verdicts, &ScenarioVerdict::refined_trans, kRefinedMaxRatio);
  const Worst two_rot = WorstOf(run, verdicts, &ScenarioVerdict::two_step_rot, kLinearMaxRatio);
  const Worst two_trans = WorstOf(run, verdicts, &ScenarioVerdict::two_step_trans, kLinearMaxRatio);
  const Worst joint_rot = WorstOf(run, verdicts, &ScenarioVerdict::joint_rot, kLinearMaxRatio);
  const Worst joint_trans = WorstOf(run, verdicts, &ScenarioVerdict::joint_trans, kLinearMaxRatio);
  int ours_failures = 0, refined_failures = 0, linear_failures = 0;
  for (const ScenarioResult& r : run.scenarios) {
    for (int m = 0; m < kBenchMethodCount; ++m) {
      if (!IsOurs(m)) continue;
      const int f = r.methods[static_cast<size_t>(m)].failures;
      ours_failures += f;
      if (m == kOursRefined) refined_failures += f;
      if (m == kOursTwoStep || m == kOursJoint) linear_failures += f;
    }
  }
  const size_t n = run.scenarios.size();
  auto ratio_line = [&](const char* what, const Worst& w, double limit) {
    const bool met = w.above == 0;
    os << "- " << what << ": **" << Verdict(met) << "** — worst " << Ratio(w.ratio) << " at "
       << w.label << "; " << w.above << " of " << n << " scenarios above " << Ratio(limit);
    if (!met) os << " (misses by " << Format("%.0f", 100.0 * (w.ratio / limit - 1.0)) << "%)";
    os << ".\n";
  };
  auto geo_line = [&](const char* what, double g) {
    const bool met = AtMost(g, kRefinedMaxGeoMean);
    os << "- " << what << ": **" << Verdict(met) << "** — " << Ratio(g) << " (target <= "
       << Ratio(kRefinedMaxGeoMean) << ")";
    if (!met) os << ", misses by " << Format("%.0f", 100.0 * (g / kRefinedMaxGeoMean - 1.0)) << "%";
    os << ".\n";
  };
  os << "## Targets\n\n";
  ratio_line("refined rotation median <= best peer in every scenario", refined_rot, kRefinedMaxRatio);
  ratio_line("refined translation median <= best peer in every scenario", refined_trans,
             kRefinedMaxRatio);
  geo_line("refined rotation, geometric mean of refined / best peer <= 0.8", geo_refined_rot);
  geo_line("refined translation, geometric mean of refined / best peer <= 0.8", geo_refined_trans);
  ratio_line("linear (two-step, the paper's) rotation <= 1.1x best peer", two_rot,
             kLinearMaxRatio);
  ratio_line("linear (two-step, the paper's) translation <= 1.1x best peer", two_trans,
             kLinearMaxRatio);
  ratio_line("linear (joint, the default) rotation <= 1.1x best peer", joint_rot,
             kLinearMaxRatio);
  ratio_line("linear (joint, the default) translation <= 1.1x best peer", joint_trans,
             kLinearMaxRatio);
  os << "- no failure of ours in non-degenerate trials: **" << Verdict(ours_failures == 0)
     << "** — " << ours_failures << " failures over " << n * static_cast<size_t>(run.trials)
     << " trials x 4 solutions (refined " << refined_failures << ", two-step + joint "
     << linear_failures << "); the protocol scenario had " << protocol.degenerate_trials
     << " degenerate trials.\n";
  if (!run.timing.empty()) {
    os << "- update + Solve <= " << Us(kUpdateMaxMedianUs) << " us median: **"
       << Verdict(full_max <= kUpdateMaxMedianUs) << "** — largest median " << Us(full_max)
       << " us over N = " << run.timing.front().stations << " ... " << run.timing.back().stations;
    if (full_max > kUpdateMaxMedianUs) {
      os << " (misses by " << Format("%.0f", 100.0 * (full_max / kUpdateMaxMedianUs - 1.0)) << "%)";
    }
    os << "; with SolveWarm " << Us(warm_max) << " us: **" << Verdict(warm_max <= kUpdateMaxMedianUs)
       << "**.\n";
    os << "- constant as stations grow (largest / smallest median over N <= "
       << Ratio(kMaxGrowthRatio) << "): **"
       << Verdict(full_max / full_min <= kMaxGrowthRatio && warm_max / warm_min <= kMaxGrowthRatio)
       << "** — Solve " << Ratio(full_max / full_min) << ", SolveWarm "
       << Ratio(warm_max / warm_min) << " (the batch recomputation grows "
       << Format("%.0f", run.timing.back().park_median_us / run.timing.front().park_median_us)
       << "x for Park).\n";
    os << "- aim: update + SolveWarm <= " << Us(kWarmAimMedianUs) << " us median: **"
       << Verdict(warm_max <= kWarmAimMedianUs) << "** — largest median " << Us(warm_max) << " us";
    if (warm_max > kWarmAimMedianUs) {
      os << " (misses by " << Format("%.0f", 100.0 * (warm_max / kWarmAimMedianUs - 1.0)) << "%)";
    }
    os << ".\n";
  }
  return os.str();
}

}  // namespace handeye::app
