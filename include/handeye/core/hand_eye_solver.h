#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "handeye/core/kronecker_accumulator.h"
#include "handeye/core/lie.h"

namespace handeye::core {

/// Which linear solution to compute from the accumulated blocks.
enum class LinearMethod {
  kTwoStep,  ///< paper §3.2: R_X from the rotation block alone (eq. 13, 15), then t_X (and scales)
  kJoint,    ///< rotation and translation rows together, weighted; accurate for small rotations
};

/// What the accumulated motions can determine: the paper's Table 1, read off the spectra.
enum class MotionCase {
  kInsufficient,     ///< too little motion: nothing is determined
  kPureTranslation,  ///< no rotation: R_X only (needs two independent translation directions)
  kSingleAxis,       ///< every rotation about one axis: R_X, t_X up to t_perp + alpha n
  kPureRotation,     ///< rotations about two or more axes, no hand translation: decoupled, full
  kGeneral,          ///< rotations about two or more axes: everything
};

enum class TranslationObservability { kNone, kLine, kFull };

struct Observability {
  MotionCase motion_case = MotionCase::kInsufficient;
  bool rotation = false;
  TranslationObservability translation = TranslationObservability::kNone;
  /// kLine: unit direction n along which t_X is free, in the frame X is expressed in
  /// (ee for eye-in-hand, base for eye-to-hand). Zero otherwise.
  Eigen::Vector3d free_axis = Eigen::Vector3d::Zero();
  /// Unknown-scale mode: whether every segment's scale is determined. True in metric mode.
  bool scale = true;
};

/// Spectral diagnostics returned with every solution.
struct Conditioning {
  /// Eigenvalues of the rotation block divided by the pair weight, ascending.
  Vector9d rotation_eigenvalues = Vector9d::Zero();
  /// Eigenvalues of sum (I - R_A)^T (I - R_A) divided by the pair weight, ascending: the
  /// conditioning of t_X given R_X.
  Eigen::Vector3d translation_eigenvalues = Eigen::Vector3d::Zero();
  /// rotation_eigenvalues(1) - rotation_eigenvalues(0): how well the null vector is isolated.
  double rotation_gap = 0.0;
  /// RMS-equivalent rotation angle (rad) of the largest and second-smallest rotation
  /// eigenvalues, used by the Table 1 thresholds (see SolverOptions).
  double rotation_excitation_rad = 0.0;
  double axis_spread_rad = 0.0;
  /// Unobservable directions of the estimate on se(3) (rotation first), as unit 6-vectors.
  std::vector<Vector6d> unobservable;
};

struct Residuals {
  /// RMS-equivalent angle of R_A R_X vs R_X R_B over pairs, degrees.
  double rotation_deg_rms = 0.0;
  /// RMS of |R_X t_B + (I - R_A) t_X - t_A| over pairs, metres.
  double translation_m_rms = 0.0;
};

/// Outcome of a solve (ceres-style summary): check status before using X.
struct HandEyeSolution {
  enum class Status {
    kFull,          ///< X fully determined
    kPartial,       ///< some of X determined (see observability); X holds the determined part
    kInsufficient,  ///< nothing determined
  };
  Status status = Status::kInsufficient;
  std::string message;
  LinearMethod method = LinearMethod::kTwoStep;
  /// T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand). For kLine translation this is
  /// t_perp, the solution orthogonal to free_axis; identity rotation when rotation unknown.
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  /// Unknown-scale mode: metres per camera unit, one per segment (segment-id order).
  std::vector<double> scales;
  /// 1-sigma of each scale where computed (the refinement's), else empty.
  std::vector<double> scale_stddevs;
  std::vector<int> scale_segments;
  Observability observability;
  Conditioning conditioning;
  Residuals residuals;
  /// Covariance of the right perturbation X Exp(d), d = [omega; v] (rad, m), from the
  /// residuals and the normal matrices, inflated for the stations that all-pairs data
  /// (KroneckerAccumulator::AddStation) reuse in every pair: about m / 2 for m stations, so
  /// that it holds the truth as often as it claims; pairs added one by one count as
  /// independent. Unobservable directions get zero (see `unobservable`).
  Matrix6d covariance = Matrix6d::Zero();
  double pair_weight = 0.0;
  /// Joint solution: the translation-row weight it used, 1/m^2 (see SolverOptions).
  double translation_weight = 0.0;
  bool usable() const { return status != Status::kInsufficient; }
};

struct SolverOptions {
  /// The joint solution is the default: as accurate as two-step for large rotations and far
  /// better for small ones (README, benchmark).
  LinearMethod method = LinearMethod::kJoint;
  /// false: camera translations are known only up to one scale per segment (SfM mode).
  bool known_scale = true;
  /// Weight of translation rows relative to rotation rows in the joint solution, 1/m^2.
  /// 0 (automatic): a first solve with 1 / mean(|t_A|^2), then a second with the
  /// maximum-likelihood weight, the ratio of the residual variances of the two row sets;
  /// both are independent of the length unit.
  double translation_weight = 0.0;
  /// Table 1 thresholds on the rotation spectrum e0 <= ... <= e8 (divided by the pair weight W;
  /// an eigenvalue e reads as the RMS-equivalent angle sqrt(e / 4)); the noise floor is
  /// max(e0, 1e-12 e8). Rotation is present when angle(e8) >= min_rotation_rad and
  /// e8 >= rotation_snr * floor.
  double min_rotation_rad = 1e-3;
  double rotation_snr = 100.0;
  /// Two or more axes when angle(e1) >= min_axis_spread_rad and
  /// e1 >= axis_snr * (1 + 30 / W) * floor: the margin grows for few pairs, whose noise
  /// eigenvalues scatter more.
  double min_axis_spread_rad = 1e-4;
  double axis_snr = 10.0;
  /// Pure translations: the translation directions span a plane when the second
  /// eigenvalue of sum t_B t_B^T exceeds this fraction of the largest (and see
  /// min_translation_f).
  double min_translation_spread = 1e-2;
  /// Pure translations count only when the camera translations follow the hand's: the F
  /// statistic of t_A = lambda R t_B (R and lambda fitted) against the residual variance,
  /// deflated for the reuse of stations by all-pairs data, must reach this. Noise around a
  /// robot that did not move gives about 1.
  double min_translation_f = 20.0;
  /// Pure rotations: the RMS hand translation |t_A| is below this multiple of the RMS
  /// residual of the translation rows at the two-step rotation (a ratio, so free of the
  /// length unit). Below it the hand translations carry no usable metric information: with
  /// unknown scale, translation and scale are then reported undetermined.
  double pure_rotation_translation_snr = 3.0;
  /// One rotation axis: the translations fix the rotation psi about the axis (eqs. 16-19)
  /// only when the screw axes of the motions are distinct parallel lines. When the standard
  /// deviation of psi, estimated from the translation residuals (inflated for the reuse of
  /// stations by all-pairs data), exceeds this (rad), the rotation counts as undetermined
  /// (all motions about one line leave psi free).
  double single_axis_max_angle_std_rad = 0.0873;
  /// Unknown scale, one axis: the F statistic of the camera terms (mean cost reduction per
  /// camera parameter over the residual variance) below which lambda and psi count as
  /// undetermined, because lambda = 0 fits about as well.
  double single_axis_min_camera_f = 20.0;
  /// RMS rotation residual (rad) of the best rotation, from the smallest eigenvalue of the
  /// rotation block, above which the motions are reported inconsistent (status insufficient):
  /// no hand-eye rotation explains them, as with the wrong setup or inverted poses. Noise of
  /// real poses gives well under a degree; 5 degrees leaves a wide margin.
  double max_rotation_residual_rad = 0.0873;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// Solves A X = X B from accumulated blocks: classifies the motions (Table 1), computes the
/// requested linear solution for what is observable, and fills conditioning, residuals and
/// covariance. Never throws on numerical outcomes; see HandEyeSolution::status.
HandEyeSolution SolveHandEye(const KroneckerAccumulator& accumulator,
                             const SolverOptions& options);

/// Recomputes residuals, covariance and unobservable directions of `solution` at its X (and
/// scales), keeping its classification: for a transform that came from elsewhere (a peer
/// solver, the refinement) judged on the same accumulated pairs.
void UpdateDiagnostics(const KroneckerAccumulator& accumulator, const SolverOptions& options,
                       HandEyeSolution* solution);

/// Warm-started fast solve for the hot path: two steps of inverse iteration on the rotation
/// block from the previous R_X, polar projection, then the translation (and scales). Only X
/// and scales are filled; status is copied from `previous`. It refines the two-step null
/// vector whatever options.method says, and reports method kTwoStep. Falls back to a full
/// solve when `previous` is not usable.
HandEyeSolution SolveHandEyeWarm(const KroneckerAccumulator& accumulator,
                                 const SolverOptions& options, const HandEyeSolution& previous);

const char* ToString(MotionCase c);
const char* ToString(TranslationObservability t);
const char* ToString(HandEyeSolution::Status s);
const char* ToString(LinearMethod m);

}  // namespace handeye::core
