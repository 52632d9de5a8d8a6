#include "handeye/core/calibration.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "handeye/core/lie.h"

namespace handeye::core {

namespace {

// Rounds of refit and re-test before the station set is taken as it stands.
constexpr int kMaxScreeningRounds = 6;
// Reconstructed camera poses: the largest RefinementResult::correlated_variance_factor (the
// generalised residuals against the reconstruction's covariance, chi-square per degree of
// freedom) under which the predicted sigma is trusted. The statistic's spread at a few dozen
// stations is about 0.1; measured (2026-12-17) 0.3 to 1.0 on the textured targetless
// scenario (the daemon's), 1.5 to 2.4 on four seeds of the chessboard's repeated pattern (up
// to 2.1 sigma) and 6.1 with the focal length 2 % wrong (33 sigma).
constexpr double kMaxReconstructionMisfit = 1.5;
// Reconstructed camera poses: the largest fraction of the stations used that may lack a joint
// covariance (modelled per station instead) in a full result. The daemon updates the
// covariance when a twentieth lack it (a Cholesky factorisation cubic in the stations).
constexpr double kMaxUncoveredFraction = 0.1;

std::string Number(double v, int digits = 3) {
  std::ostringstream os;
  os.precision(digits);
  os << v;
  return os.str();
}

std::vector<Station> Subset(const std::vector<Station>& stations, const std::vector<int>& used) {
  std::vector<Station> out;
  out.reserve(used.size());
  for (int i : used) out.push_back(stations[static_cast<size_t>(i)]);
  return out;
}

// The segment ids of the used stations, ascending: the order of a refinement's scales.
std::vector<int> SegmentIds(const std::vector<Station>& stations, const std::vector<int>& used) {
  std::vector<int> ids;
  for (int i : used) ids.push_back(stations[static_cast<size_t>(i)].segment);
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  return ids;
}

// The linear solution on a subset of the stations, with the estimator that holds its blocks
// (for diagnostics of other estimates on the same pairs). The per-pair gate is off: the
// station screening replaces it.
struct LinearStage {
  explicit LinearStage(const EstimatorOptions& options) : estimator(options) {}
  IncrementalEstimator estimator;
  HandEyeSolution solution;
};

LinearStage SolveLinear(const std::vector<Station>& stations, const std::vector<int>& used,
                        Setup setup, const CalibrationOptions& options, LinearMethod method) {
  EstimatorOptions eo;
  eo.solver = options.solver;
  eo.solver.method = method;
  eo.gate_enabled = false;
  LinearStage stage(eo);
  if (options.pairs == PairPolicy::kAll) {
    for (int i : used) stage.estimator.AddStation(stations[static_cast<size_t>(i)], setup);
  } else {
    for (size_t k = 0; k + 1 < used.size(); ++k) {
      const Station& a = stations[static_cast<size_t>(used[k])];
      const Station& b = stations[static_cast<size_t>(used[k + 1])];
      if (a.segment == b.segment) stage.estimator.AddPair(MakePair(setup, a, b));
    }
  }
  stage.solution = stage.estimator.Solve();
  return stage;
}

// The whitened squared residual of every station against a refinement fitted to `used`
// (stations of a segment without a fitted scale get infinity), with the rotation angle and
// translation norm of the residual for messages.
struct StationTest {
  std::vector<double> squared;  // r^T S^-1 r
  std::vector<double> rotation_rad;
  std::vector<double> translation;
};

StationTest TestStations(const std::vector<Station>& stations, const std::vector<int>& used,
                         Setup setup, bool known_scale, const RefinementResult& fit) {
  // The scale and the reference frame of each segment the fit had (one Z in metric mode).
  std::map<int, double> scale_of_segment;
  std::map<int, Eigen::Isometry3d> z_of_segment;
  if (!known_scale) {
    const std::vector<int> ids = SegmentIds(stations, used);
    for (size_t k = 0; k < ids.size() && k < fit.scales.size(); ++k) {
      scale_of_segment[ids[k]] = fit.scales[k];
      z_of_segment[ids[k]] = k < fit.Zs.size() ? fit.Zs[k] : fit.Z;
    }
  }
  StationTest test;
  for (const Station& s : stations) {
    double scale = 1.0;
    Eigen::Isometry3d Z = fit.Z;
    if (!known_scale) {
      const auto it = scale_of_segment.find(s.segment);
      if (it == scale_of_segment.end()) {
        test.squared.push_back(std::numeric_limits<double>::infinity());
        test.rotation_rad.push_back(std::numeric_limits<double>::quiet_NaN());
        test.translation.push_back(std::numeric_limits<double>::quiet_NaN());
        continue;
      }
      scale = it->second;
      Z = z_of_segment.at(s.segment);
    }
    const StationResidual r = EvaluateStationResidual(s, setup, fit.X, Z, scale, fit.noise);
    const Eigen::LLT<Matrix6d> llt(r.covariance);
    const double squared = llt.info() == Eigen::Success
                               ? r.residual.dot(llt.solve(r.residual))
                               : std::numeric_limits<double>::infinity();
    test.squared.push_back(std::isfinite(squared) ? squared : std::numeric_limits<double>::infinity());
    test.rotation_rad.push_back(r.residual.head<3>().norm());
    test.translation.push_back(r.residual.tail<3>().norm());
  }
  return test;
}

// Whether the stations are screened: enabled, and enough of them to outvote one.
bool Screens(const std::vector<Station>& stations, const CalibrationOptions& options) {
  return options.screening.enabled &&
         static_cast<int>(stations.size()) >= options.screening.min_stations;
}

// Step 1: the stations that agree with the consensus (all of them when screening is off or
// there are too few stations to outvote one).
std::vector<int> ScreenByConsensus(const std::vector<Station>& stations, Setup setup,
                                   const CalibrationOptions& options, ConsensusResult* consensus,
                                   std::vector<std::string>* notes) {
  std::vector<int> used;
  const bool screen = Screens(stations, options);
  if (screen) {
    SolverOptions solver = options.solver;
    solver.method = LinearMethod::kJoint;
    *consensus = FindConsensus(stations, setup, solver, options.screening);
    if (!consensus->ok) notes->push_back("station screening skipped: " + consensus->message);
  }
  for (size_t i = 0; i < stations.size(); ++i) {
    if (!consensus->ok || consensus->inlier[i]) used.push_back(static_cast<int>(i));
  }
  return used;
}

// Step 3: robust then plain maximum likelihood, with the station test between fits.
struct FitOutcome {
  std::vector<int> used;
  LinearStage linear;
  RefinementResult fit;
  bool refined = false;
  StationTest test;
  double threshold = 0.0;
  std::vector<int> fit_used;  // the set `fit` was made on
  bool verified = true;       // the fit passed the station test on a settled set
  bool no_fit = false;        // the test rejected nearly everything
};

// The station test's threshold on a whitened squared residual: the quantile at
// 1 - outlier_probability / tested (a Bonferroni bound over the stations tested). With the
// noise estimated from the fit's residuals the test is studentized, 6 F(6, dof) with
// dof = 6 used - RefinementParameters(scales), instead of chi-square(6), which matters with few
// stations.
double StationTestThreshold(const CalibrationOptions& options, bool estimated_noise, size_t tested,
                            size_t used, size_t scales) {
  const double p =
      1.0 - options.screening.outlier_probability / static_cast<double>(std::max<size_t>(tested, 1));
  const double dof = 6.0 * static_cast<double>(used) - RefinementParameters(static_cast<int>(scales));
  return estimated_noise && dof > 0.0 ? StudentizedStationQuantile(p, dof) : ChiSquareQuantile(p, 6);
}

// Unknown scale: leaves out the stations of segments that keep fewer than
// kMinSegmentStations in `used` (their scale and reference frame cannot be fitted).
void DropThinSegments(const std::vector<Station>& stations, bool known_scale, std::vector<int>* used) {
  if (known_scale) return;
  std::map<int, int> count;
  for (int i : *used) ++count[stations[static_cast<size_t>(i)].segment];
  used->erase(std::remove_if(used->begin(), used->end(),
                             [&](int i) { return count[stations[static_cast<size_t>(i)].segment] < kMinSegmentStations; }),
              used->end());
}

// A settled fit as reported: with joint camera-pose covariances that weight the fit, refitted
// from the per-station fit that the station test judged, this time weighted by them, unless
// the caller's options say not to (RefinementOptions::generalised; `ro` is the screening's,
// with it off). A refit that fails leaves the tested one. The exits that report a fit the
// screening did not settle (partial) keep the per-station fit.
void Generalise(const std::vector<Station>& stations, Setup setup, const CalibrationOptions& options,
                RefinementOptions ro, const std::vector<CameraPoseCovariance>& correlated, FitOutcome* out) {
  if (!options.refinement.generalised || correlated.empty() ||
      !std::all_of(correlated.begin(), correlated.end(), [](const CameraPoseCovariance& c) { return c.weights_fit; })) {
    return;
  }
  ro.generalised = true;
  if (ro.estimate_noise) ro.initial_noise = out->fit.noise;
  const RefinementResult fit = RefineHandEye(Subset(stations, out->used), setup, out->fit.X, out->fit.scales, ro, correlated);
  if (fit.usable()) out->fit = fit;
}

FitOutcome FitAndTest(const std::vector<Station>& stations, Setup setup,
                      const CalibrationOptions& options, std::vector<int> used,
                      LinearMethod linear_method, const std::vector<CameraPoseCovariance>& correlated,
                      std::vector<std::string>* notes) {
  DropThinSegments(stations, options.solver.known_scale, &used);
  const bool screen = Screens(stations, options);
  FitOutcome out{used, SolveLinear(stations, used, setup, options, linear_method), {}, false, {}, 0.0, {}};
  for (int round = 0; round < kMaxScreeningRounds; ++round) {
    if (out.linear.solution.status != HandEyeSolution::Status::kFull) {
      if (out.refined) {
        // The new set lost what the previous fit had: report that fit on its own set.
        out.used = out.fit_used;
        out.linear = SolveLinear(stations, out.used, setup, options, linear_method);
        out.verified = false;
        notes->push_back("the station set after the test no longer determines X; reporting the "
                         "previous fit");
      }
      return out;
    }
    // The first fit is seeded by the joint solution, whatever is reported; a refit on the
    // tested set starts where the previous fit ended, with its noise estimate.
    RefinementOptions ro = options.refinement;
    ro.generalised = false;  // the test judges the per-station fit (Generalise)
    Eigen::Isometry3d X0;
    std::vector<double> scales0;
    if (out.refined && (options.solver.known_scale ||
                        SegmentIds(stations, out.used).size() == out.fit.scales.size())) {
      X0 = out.fit.X;
      scales0 = out.fit.scales;
      if (ro.estimate_noise) ro.initial_noise = out.fit.noise;
    } else {
      const HandEyeSolution seed =
          linear_method == LinearMethod::kJoint
              ? out.linear.solution
              : SolveLinear(stations, out.used, setup, options, LinearMethod::kJoint).solution;
      X0 = seed.X;
      scales0 = seed.scales;
    }
    if (screen && round == 0) {
      // The robust fit only decides which stations the test keeps, and its noise estimate
      // only scales that test; the plain refit that follows settles both, and re-admits a
      // station rejected on a rough scale. One round of noise estimation suffices here.
      ro.loss = RefinementOptions::Loss::kCauchy;
      ro.max_noise_rounds = 1;
    } else if (screen) {
      ro.loss = RefinementOptions::Loss::kNone;
    }
    // The robust round's covariance is never reported (a plain refit always follows): the
    // sandwich over the joint covariances, cubic in the stations, is left to the plain ones.
    static const std::vector<CameraPoseCovariance> kNone;
    const RefinementResult fit = RefineHandEye(Subset(stations, out.used), setup, X0, scales0, ro,
                                               screen && round == 0 ? kNone : correlated);
    if (!fit.usable()) {
      notes->push_back("refinement failed: " + fit.message);
      if (out.refined) {
        out.used = out.fit_used;
        out.linear = SolveLinear(stations, out.used, setup, options, linear_method);
      }
      out.verified = false;
      return out;
    }
    out.fit = fit;
    out.fit_used = out.used;
    out.threshold = StationTestThreshold(options, ro.estimate_noise, stations.size(),
                                         out.used.size(), fit.scales.size());
    out.refined = true;
    out.test = TestStations(stations, out.used, setup, options.solver.known_scale, fit);
    if (!screen) {
      // Too few stations to outvote one, or screening off: the test still judges the fit.
      for (size_t i = 0; i < stations.size(); ++i) {
        if (!(out.test.squared[i] <= out.threshold)) {
          out.verified = false;
          notes->push_back("station " + std::to_string(i) + " does not fit the model (whitened "
                           "residual " + Number(out.test.squared[i]) + " above " +
                           Number(out.threshold) + "), and it is not screened");
        }
      }
      Generalise(stations, setup, options, ro, correlated, &out);
      return out;
    }
    std::vector<int> next;
    for (size_t i = 0; i < stations.size(); ++i) {
      if (out.test.squared[i] <= out.threshold) next.push_back(static_cast<int>(i));
    }
    DropThinSegments(stations, options.solver.known_scale, &next);
    const bool plain = ro.loss == RefinementOptions::Loss::kNone;
    if (next == out.used && plain) {
      Generalise(stations, setup, options, ro, correlated, &out);
      return out;
    }
    if (next.size() < 3) {
      out.verified = false;
      out.no_fit = true;
      notes->push_back("the station test left fewer than 3 stations: no set of stations fits one X");
      return out;
    }
    if (next != out.used) {
      out.used = std::move(next);
      out.linear = SolveLinear(stations, out.used, setup, options, linear_method);
    }
  }
  // Not settled: report the last fit on the set it was made on.
  out.used = out.fit_used;
  out.linear = SolveLinear(stations, out.used, setup, options, linear_method);
  out.verified = false;
  notes->push_back("station set did not settle after " + std::to_string(kMaxScreeningRounds) +
                   " rounds of refit and test");
  return out;
}

std::vector<RejectedStation> Rejections(const std::vector<Station>& stations,
                                        const std::vector<int>& used,
                                        const ConsensusResult& consensus, const FitOutcome& fit) {
  std::vector<RejectedStation> rejected;
  std::map<int, int> used_in_segment;
  for (int i : used) ++used_in_segment[stations[static_cast<size_t>(i)].segment];
  size_t k = 0;
  for (size_t i = 0; i < stations.size(); ++i) {
    if (k < used.size() && used[k] == static_cast<int>(i)) {
      ++k;
      continue;
    }
    RejectedStation r;
    r.index = static_cast<int>(i);
    r.utime = stations[i].utime;
    // Failed the test on a residual of its own, rather than for want of its segment's fit.
    const bool failed = fit.refined && i < fit.test.squared.size() && std::isfinite(fit.test.squared[i]) &&
                        fit.test.squared[i] > fit.threshold;
    if (!failed && used_in_segment[stations[i].segment] < kMinSegmentStations) {
      r.reason = "its segment keeps fewer than " + std::to_string(kMinSegmentStations) +
                 " stations: too few to fit the segment's scale and reference frame";
    } else if (fit.refined && i < fit.test.squared.size()) {
      r.reason = "whitened residual " + Number(fit.test.squared[i]) +
                 " above the station-test threshold " + Number(fit.threshold) + " (rotation " +
                 Number(fit.test.rotation_rad[i] * 180.0 / M_PI) + " deg, translation " +
                 Number(fit.test.translation[i]) + " off the fitted model)";
    } else if (consensus.ok) {
      r.reason = "disagrees with the consensus of the other stations (rotation " +
                 Number(consensus.rotation_residual_rad[i] * 180.0 / M_PI) + " deg, translation " +
                 Number(consensus.translation_residual[i]) + "; robust sigma " +
                 Number(consensus.rotation_sigma_rad * 180.0 / M_PI) + " deg, " +
                 Number(consensus.translation_sigma) + ")";
    } else {
      r.reason = "left out by the station screening";
    }
    rejected.push_back(std::move(r));
  }
  return rejected;
}

// RMS camera-to-target distance over the used stations, metric (each station after its
// segment's scale).
double CameraDistance(const std::vector<Station>& stations, const std::vector<int>& used,
                      const HandEyeSolution& sol) {
  std::map<int, double> scale_of_segment;
  for (size_t k = 0; k < sol.scales.size() && k < sol.scale_segments.size(); ++k) {
    scale_of_segment[sol.scale_segments[k]] = sol.scales[k];
  }
  double sum = 0.0;
  for (int i : used) {
    const Station& s = stations[static_cast<size_t>(i)];
    const auto it = scale_of_segment.find(s.segment);
    const double scale = it == scale_of_segment.end() ? 1.0 : it->second;
    sum += scale * scale * s.T_cam_ref.translation().squaredNorm();
  }
  return used.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(used.size()));
}

void Downgrade(HandEyeSolution* sol, HandEyeSolution::Status status, const std::string& why,
               std::vector<std::string>* notes) {
  if (status == HandEyeSolution::Status::kInsufficient ||
      sol->status == HandEyeSolution::Status::kFull) {
    sol->status = status;
  }
  if (status == HandEyeSolution::Status::kInsufficient) sol->observability.rotation = false;
  if (status != HandEyeSolution::Status::kFull) {
    sol->observability.translation = TranslationObservability::kNone;
  }
  notes->push_back(why);
}

// Step 4: the status test.
void JudgeStatus(const std::vector<Station>& stations, const Calibration& cal,
                 const FitOutcome& fit, const CalibrationOptions& options, HandEyeSolution* sol,
                 std::vector<std::string>* notes) {
  if (sol->status == HandEyeSolution::Status::kInsufficient) return;
  if (fit.no_fit) {
    Downgrade(sol, HandEyeSolution::Status::kInsufficient, "the stations do not fit one rigid X", notes);
    return;
  }
  if (!fit.verified || (options.method == CalibrationMethod::kRefined &&
                        sol->status == HandEyeSolution::Status::kFull && !cal.refined)) {
    Downgrade(sol, HandEyeSolution::Status::kPartial,
              "not verified against the station noise model (see above)", notes);
  }
  const int used = static_cast<int>(fit.fit_used.size());
  const int uncovered = used - fit.fit.correlated_stations;
  const bool modelled = cal.refined && uncovered <= static_cast<int>(kMaxUncoveredFraction * used);
  if (options.reconstructed_camera_poses && sol->status == HandEyeSolution::Status::kFull) {
    // Everything stays determined; what is not known is how far to trust it.
    if (!modelled) {
      sol->status = HandEyeSolution::Status::kPartial;
      notes->push_back("camera poses from one reconstruction: the correlated errors of " +
                       std::to_string(cal.refined ? uncovered : used) + " of the " + std::to_string(used) +
                       " stations used are not in the predicted sigma, which may be several times too small");
    } else if (!std::isfinite(fit.fit.correlated_variance_factor)) {
      sol->status = HandEyeSolution::Status::kPartial;
      notes->push_back("the reconstruction's covariance could not be tested against the residuals "
                       "(their joint covariance is singular: a robot noise of zero? or no degree of "
                       "freedom is left), so the predicted sigma cannot be trusted");
    } else if (!(fit.fit.correlated_variance_factor <= kMaxReconstructionMisfit)) {
      sol->status = HandEyeSolution::Status::kPartial;
      notes->push_back("the reconstruction does not fit the robot's motions: the residuals are " +
                       Number(fit.fit.correlated_variance_factor) +
                       " times (squared, per degree of freedom) what its covariance predicts (bound " +
                       Number(kMaxReconstructionMisfit) +
                       "), so the predicted sigma cannot be trusted (intrinsics off, a repetitive or "
                       "moving scene?)");
    }
  }
  const StatusBounds& b = options.bounds;
  const double n = static_cast<double>(stations.size());
  const double rejected_fraction = n > 0.0 ? static_cast<double>(cal.rejected.size()) / n : 0.0;
  if (rejected_fraction > b.max_rejected_fraction) {
    Downgrade(sol, HandEyeSolution::Status::kInsufficient,
              "no clear consensus: " + std::to_string(cal.rejected.size()) + " of " +
                  std::to_string(stations.size()) + " stations rejected (bound " +
                  Number(100.0 * b.max_rejected_fraction) + " %)",
              notes);
    return;
  }
  const double distance = CameraDistance(stations, cal.used, *sol);
  if (!(std::isfinite(distance) && distance > 0.0)) {
    Downgrade(sol, HandEyeSolution::Status::kInsufficient,
              "the camera-to-target distance is not a positive number", notes);
    return;
  }
  if (cal.refined) {
    const PoseNoise& e = cal.noise;
    const double rot_noise = std::hypot(e.robot_rot_rad, e.camera_rot_rad);
    const double trans_noise = std::hypot(e.robot_trans_m, e.camera_trans_m);
    if (!(rot_noise <= b.max_rotation_noise_rad)) {
      Downgrade(sol, HandEyeSolution::Status::kInsufficient,
                "the stations do not fit one rigid X: estimated rotation noise " +
                    Number(rot_noise * 180.0 / M_PI) + " deg per pose (bound " +
                    Number(b.max_rotation_noise_rad * 180.0 / M_PI) + " deg)",
                notes);
      return;
    }
    if (!(trans_noise <= b.max_translation_noise_fraction * distance)) {
      Downgrade(sol, HandEyeSolution::Status::kInsufficient,
                "the stations do not fit one rigid X: estimated translation noise " +
                    Number(trans_noise) + " per pose, " + Number(100.0 * trans_noise / distance) +
                    " % of the camera distance (bound " +
                    Number(100.0 * b.max_translation_noise_fraction) + " %)",
                notes);
      return;
    }
  }
  const Matrix6d& C = sol->covariance;
  // A covariance that could not be formed (NaN) says nothing: not determined.
  auto block_std = [](const Eigen::Matrix3d& block) {
    const double trace = block.trace();
    return block.allFinite() && trace >= 0.0 ? std::sqrt(trace)
                                             : std::numeric_limits<double>::infinity();
  };
  const double rot_std = block_std(C.topLeftCorner<3, 3>());
  const double trans_std = block_std(C.bottomRightCorner<3, 3>());
  if (sol->observability.rotation && !(rot_std <= b.max_rotation_std_rad)) {
    Downgrade(sol, HandEyeSolution::Status::kInsufficient,
              "rotation not determined: predicted 1-sigma " + Number(rot_std * 180.0 / M_PI) +
                  " deg (bound " + Number(b.max_rotation_std_rad * 180.0 / M_PI) + " deg)",
              notes);
    return;
  }
  if (sol->observability.translation != TranslationObservability::kNone &&
      !(trans_std <= b.max_translation_std_fraction * distance)) {
    Downgrade(sol, HandEyeSolution::Status::kPartial,
              "translation not determined: predicted 1-sigma " + Number(trans_std) + ", " +
                  Number(100.0 * trans_std / distance) + " % of the camera distance (bound " +
                  Number(100.0 * b.max_translation_std_fraction) + " %)",
              notes);
  }
}

LinearMethod LinearMethodOf(CalibrationMethod m) {
  return m == CalibrationMethod::kTwoStep ? LinearMethod::kTwoStep : LinearMethod::kJoint;
}

}  // namespace

void StatusBounds::Validate() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      throw std::invalid_argument(std::string("bounds.") + name + " must be > 0, got " +
                                  std::to_string(v));
    }
  };
  positive(max_rotation_std_rad, "max_rotation_std_rad");
  positive(max_translation_std_fraction, "max_translation_std_fraction");
  positive(max_rotation_noise_rad, "max_rotation_noise_rad");
  positive(max_translation_noise_fraction, "max_translation_noise_fraction");
  if (!(max_rejected_fraction >= 0.0 && max_rejected_fraction < 1.0)) {
    throw std::invalid_argument("bounds.max_rejected_fraction must be in [0, 1), got " +
                                std::to_string(max_rejected_fraction));
  }
}

void CalibrationOptions::Validate() const {
  solver.Validate();
  refinement.Validate();
  screening.Validate();
  bounds.Validate();
}

Calibration CalibrateStations(const std::vector<Station>& stations, Setup setup,
                              const CalibrationOptions& options,
                              const std::vector<CameraPoseCovariance>& correlated) {
  options.Validate();
  Calibration cal;
  if (stations.size() < 3) {
    cal.solution.message = "too few stations: " + std::to_string(stations.size()) + " (need at least 3)";
    cal.method = ToString(options.method);
    return cal;
  }
  ConsensusResult consensus;
  const std::vector<int> agreeing = ScreenByConsensus(stations, setup, options, &consensus, &cal.notes);
  const LinearMethod linear_method = LinearMethodOf(options.method);
  FitOutcome fit = FitAndTest(stations, setup, options, agreeing, linear_method, correlated, &cal.notes);

  cal.used = fit.used;
  cal.rejected = Rejections(stations, cal.used, consensus, fit);
  cal.pairs_used = fit.linear.estimator.counters().accepted;
  cal.refined = fit.refined;
  cal.refinement = fit.fit;
  cal.noise = fit.refined ? fit.fit.noise : options.refinement.noise;
  HandEyeSolution& sol = cal.solution;
  sol = fit.linear.solution;
  cal.method = ToString(linear_method);
  if (options.method == CalibrationMethod::kRefined && fit.refined) {
    sol.X = fit.fit.X;
    sol.scales = fit.fit.scales;
    sol.scale_stddevs = fit.fit.scale_stddevs;
    UpdateDiagnostics(fit.linear.estimator.accumulator(), fit.linear.estimator.options().solver, &sol);
    sol.covariance = fit.fit.covariance;
    cal.method = "refined";
  } else if (options.method == CalibrationMethod::kRefined &&
             sol.status != HandEyeSolution::Status::kFull) {
    cal.notes.push_back("not refined (the motions do not determine X fully)");
  }
  JudgeStatus(stations, cal, fit, options, &sol, &cal.notes);
  for (const std::string& note : cal.notes) sol.message += "; " + note;
  return cal;
}

Calibration CalibrateLinear(const std::vector<Station>& stations, Setup setup,
                            const CalibrationOptions& options) {
  options.Validate();
  Calibration cal;
  const LinearMethod method = LinearMethodOf(options.method);
  cal.method = ToString(method);
  if (stations.size() < 3) {
    cal.solution.message = "too few stations: " + std::to_string(stations.size()) + " (need at least 3)";
    return cal;
  }
  std::vector<int> all(stations.size());
  for (size_t i = 0; i < stations.size(); ++i) all[i] = static_cast<int>(i);
  // Verified as far as this function goes: the caller tested the stations.
  const FitOutcome fit{all, SolveLinear(stations, all, setup, options, method), {}, false, {}, 0.0, {}};
  cal.used = fit.used;
  cal.pairs_used = fit.linear.estimator.counters().accepted;
  cal.noise = options.refinement.noise;
  cal.solution = fit.linear.solution;
  CalibrationOptions linear = options;
  linear.method = method == LinearMethod::kTwoStep ? CalibrationMethod::kTwoStep
                                                   : CalibrationMethod::kJoint;
  JudgeStatus(stations, cal, fit, linear, &cal.solution, &cal.notes);
  for (const std::string& note : cal.notes) cal.solution.message += "; " + note;
  return cal;
}

bool AgreesWithCalibration(const Station& station, Setup setup, const Calibration& cal,
                           const CalibrationOptions& options) {
  if (!cal.refined || !options.solver.known_scale) return false;
  const RefinementResult& fit = cal.refinement;
  const StationTest test = TestStations({station}, {}, setup, true, fit);
  const size_t n = cal.used.size() + 1;
  return test.squared.front() <= StationTestThreshold(options, options.refinement.estimate_noise, n, n, 0);
}

const char* ToString(CalibrationMethod m) {
  switch (m) {
    case CalibrationMethod::kRefined: return "refined";
    case CalibrationMethod::kJoint: return "joint";
    case CalibrationMethod::kTwoStep: return "two-step";
  }
  return "unknown";
}

}  // namespace handeye::core
