#pragma once

// The Table 1 classification step of SolveHandEye (docs/architecture.md, "Table 1
// classification"), internal to core and its tests: which row of the paper's Table 1 the
// accumulated motions fall in, and what that row determines.

#include <string>

#include <Eigen/Core>

#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/kronecker_accumulator.h"

namespace handeye::core {

struct MotionClassification {
  /// The row and what it determines: `motion_case`, and `rotation`, `translation` and
  /// `free_axis` as the row promises them (general and pure rotation: R_X and t_X; one axis:
  /// R_X and t_X up to the free axis n_A; pure translation: R_X only; insufficient: nothing).
  /// The one-axis promise holds only when the translations fix the angle about the axis,
  /// which the rotation step finds out. `scale` is left to the translation step.
  Observability observability;
  /// Why nothing is determined: no pairs, inconsistent motions, or too little motion. Empty
  /// when the row determines something.
  std::string undetermined;
  /// sqrt(1.5 e0) exceeds max_rotation_residual_rad: no rotation fits the motions.
  bool inconsistent = false;
  /// The spectra the tests read: e0 <= ... <= e8 of RotationBlock() / W, the eigenvalues of
  /// sum (I - R_A)^T (I - R_A) / W, gap and equivalent angles; `unobservable` is left empty.
  Conditioning conditioning;
  /// General motion and pure rotation: the two-step rotation, V = unvec_c(v0) of the null
  /// vector v0 of the rotation block (eq. 13), ProjectToSO3(Eq15Factor(V) V) (eq. 15), and
  /// whether det V != 0 made it possible. The pure-rotation test is made at this rotation.
  Eigen::Matrix3d two_step_rotation = Eigen::Matrix3d::Identity();
  bool two_step_ok = false;
};

/// Classifies the accumulated motions by the Table 1 tests in their documented order:
/// no pairs; inconsistent (sqrt(1.5 e0) > max_rotation_residual_rad); rotation present
/// (angle(e8) >= min_rotation_rad, e8 >= rotation_snr floor, floor = max(e0, 1e-12 e8)); two
/// or more axes (angle(e1) >= min_axis_spread_rad, e1 >= axis_snr (1 + 30 / W) floor), then
/// pure rotation when the RMS hand translation is below pure_rotation_translation_snr times
/// the RMS translation residual at the two-step rotation, else general; one axis, n_A the
/// smallest eigenvector of sum (I - R_A)^T (I - R_A); pure translation when sum t_B t_B^T
/// spans a plane (second eigenvalue >= min_translation_spread times the largest) and the
/// translations pass the F test at min_translation_f; otherwise insufficient.
MotionClassification ClassifyMotions(const KroneckerAccumulator& accumulator,
                                     const SolverOptions& options);

}  // namespace handeye::core
