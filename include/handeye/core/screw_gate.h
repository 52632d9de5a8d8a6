#pragma once

#include <cstdint>

#include "handeye/core/motion.h"

namespace handeye::core {

/// Why a motion pair was refused before it reached the normal equations.
enum class GateVerdict {
  kAccepted,
  kNonFinite,         ///< NaN or infinity in A or B
  kAngleMismatch,     ///< rotation angles of A and B differ (screw congruence, Chen 1991)
  kPitchMismatch,     ///< metric mode: translations along the screw axis differ
  kSegmentLimit,      ///< passed the gate, but would open a scale segment beyond the limit
};

/// Screw-congruence gate. A X = X B implies that A and B are conjugate, so they share the
/// rotation angle and, with metric translations, the translation along the screw axis
/// (n_A . t_A = n_B . t_B, since R_X n_B = n_A and n_A^T (I - R_A) = 0).
struct ScrewGateOptions {
  double max_angle_error_rad = 0.035;  ///< |theta_A - theta_B| above this is refused (2 deg)
  /// |n_A.t_A - n_B.t_B| above this plus max_angle_error_rad / theta * |t| (the pitch change
  /// an axis tilted by the angle tolerance would cause) is refused.
  double max_pitch_error_m = 0.05;
  /// The axial test needs a defined axis: it is skipped below this rotation angle.
  double min_angle_for_pitch_rad = 0.05;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// Counts of what the gate did.
struct GateCounters {
  int64_t accepted = 0;
  int64_t non_finite = 0;
  int64_t angle_mismatch = 0;
  int64_t pitch_mismatch = 0;
  int64_t segment_limit = 0;
  int64_t rejected() const { return non_finite + angle_mismatch + pitch_mismatch + segment_limit; }
  void Count(GateVerdict v);
};

/// Judges one pair; `metric` enables the axial-translation test (camera translations in metres).
GateVerdict CheckScrewCongruence(const MotionPair& pair, bool metric,
                                 const ScrewGateOptions& options);

/// Human-readable name of a verdict ("angle mismatch", ...).
const char* ToString(GateVerdict v);

}  // namespace handeye::core
