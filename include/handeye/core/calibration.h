#pragma once

#include <string>
#include <vector>

#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/incremental_estimator.h"
#include "handeye/core/motion.h"
#include "handeye/core/refinement.h"
#include "handeye/core/station_screening.h"

namespace handeye::core {

/// Which estimate CalibrateStations reports.
enum class CalibrationMethod {
  kRefined,  ///< maximum likelihood over the stations (RefineHandEye), seeded by the joint solution
  kJoint,    ///< the joint linear solution
  kTwoStep,  ///< the paper's two-step linear solution
};

/// When a result may be called full (CalibrateStations' status test). The translation
/// bounds are relative, so that they hold in any length unit.
struct StatusBounds {
  /// Largest predicted 1-sigma rotation error (square root of the trace of the rotation
  /// block of the covariance) of a determined rotation, rad.
  double max_rotation_std_rad = 0.0175;
  /// Largest predicted 1-sigma translation error of a determined translation, as a fraction
  /// of the RMS camera-to-target distance |t_cam_ref| (metric, after the scale).
  double max_translation_std_fraction = 0.02;
  /// Largest estimated rotation noise per pose (robot and camera combined, 1 sigma), rad:
  /// beyond it the data do not fit the rigid model (a mount that slips, wrong poses).
  double max_rotation_noise_rad = 0.035;
  /// Largest estimated translation noise per pose, as a fraction of the RMS
  /// camera-to-target distance.
  double max_translation_noise_fraction = 0.05;
  /// Largest fraction of stations the screening may reject: beyond it there is no clear
  /// majority to call the consensus.
  double max_rejected_fraction = 0.34;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

struct CalibrationOptions {
  CalibrationMethod method = CalibrationMethod::kRefined;
  PairPolicy pairs = PairPolicy::kAll;
  /// solver.known_scale false: camera translations up to one scale per segment.
  SolverOptions solver;
  RefinementOptions refinement;
  ScreeningOptions screening;
  StatusBounds bounds;
  /// The camera poses come from one reconstruction (the targetless mode, vision's
  /// ReconstructKeyframes): their errors are correlated through the shared structure, which
  /// per-station noise does not model (on the synthetic targetless scenario the true error was
  /// 1 to 7 times that predicted sigma). Unless CalibrateStations is given the reconstruction's
  /// joint covariances for the stations it uses (the predicted sigma is then the sandwich over
  /// them, RefinementResult::covariance), a full status is reported as partial (the
  /// observability stays full) with a note saying so, however small the predicted sigma. Up to
  /// a tenth of them may lack one (the daemon's newest, between its covariance updates): their
  /// camera errors are modelled per station.
  bool reconstructed_camera_poses = false;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// The outcome of CalibrateStations: the solution with its honest status, which stations
/// were used and which were left out.
struct Calibration {
  /// status, X, scales, observability, conditioning, residuals (over the used stations'
  /// pairs) and covariance (the refinement's for kRefined, else the linear solution's).
  HandEyeSolution solution;
  /// "refined", "joint" or "two-step": the method that produced solution.X.
  std::string method;
  std::vector<int> used;  ///< indices of the stations the estimate rests on, ascending
  std::vector<RejectedStation> rejected;
  /// The noise model of the final weighting (estimated unless refinement.estimate_noise is
  /// off); meaningful when refined is true.
  PoseNoise noise;
  bool refined = false;
  RefinementResult refinement;
  int64_t pairs_used = 0;
  /// Status downgrades and notes, one line each (also summarised in solution.message).
  std::vector<std::string> notes;
};

/// Calibrates X from stations the way the CLI and the daemon report it, as named steps:
/// 1. screening by consensus over station triplets (FindConsensus),
/// 2. the linear solution on the agreeing stations (all pairs through per-station sums),
/// 3. for a full linear solution: maximum likelihood with estimated noise, robust (Cauchy)
///    first, then a chi-square test of every station's whitened residual against the fitted
///    model; rejected stations leave, accepted ones return, and the fit is repeated without
///    robust loss until the set settles,
/// 4. the status test: full only when the residuals fit the noise model (estimated noise
///    within the bounds, few enough rejections) and every determined part has a small
///    predicted standard deviation (bounds); otherwise what is determined is reported as
///    partial, or nothing (insufficient).
/// Never throws on numerical outcomes. Throws std::invalid_argument when the options are
/// invalid.
/// `correlated`: joint covariances of the stations' camera poses (RefineHandEye's), for the
/// refinement's covariance.
Calibration CalibrateStations(const std::vector<Station>& stations, Setup setup,
                              const CalibrationOptions& options,
                              const std::vector<CameraPoseCovariance>& correlated = {});

/// The linear (joint) solution on all the given stations, without screening or refinement:
/// the estimate of the moment while a full CalibrateStations runs elsewhere. Its status is
/// Table 1's, downgraded by the bounds on the linear solution's predicted standard deviations
/// (StatusBounds) like step 4; whether the stations fit one X is not tested here (the caller
/// gives stations it has tested, see AgreesWithCalibration). method is the linear method's.
Calibration CalibrateLinear(const std::vector<Station>& stations, Setup setup,
                            const CalibrationOptions& options);

/// Whether a station taken after `cal` agrees with it: its whitened residual against cal's
/// refinement (X, Z and the estimated noise) within the threshold the station test of step 3
/// would apply with the station added. False when cal was not refined or the camera
/// translations are known only up to scale (the new station's scale is not fitted).
bool AgreesWithCalibration(const Station& station, Setup setup, const Calibration& cal,
                           const CalibrationOptions& options);

const char* ToString(CalibrationMethod m);

}  // namespace handeye::core
