#include "handeye/core/screw_gate.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "handeye/core/lie.h"

namespace handeye::core {

void ScrewGateOptions::Validate() const {
  if (!(max_angle_error_rad > 0.0)) {
    throw std::invalid_argument("gate.max_angle_error_rad must be > 0, got " +
                                std::to_string(max_angle_error_rad));
  }
  if (!(max_pitch_error_m > 0.0)) {
    throw std::invalid_argument("gate.max_pitch_error_m must be > 0, got " +
                                std::to_string(max_pitch_error_m));
  }
  if (!(min_angle_for_pitch_rad >= 0.0)) {
    throw std::invalid_argument("gate.min_angle_for_pitch_rad must be >= 0, got " +
                                std::to_string(min_angle_for_pitch_rad));
  }
}

void GateCounters::Count(GateVerdict v) {
  switch (v) {
    case GateVerdict::kAccepted: ++accepted; break;
    case GateVerdict::kNonFinite: ++non_finite; break;
    case GateVerdict::kAngleMismatch: ++angle_mismatch; break;
    case GateVerdict::kPitchMismatch: ++pitch_mismatch; break;
    case GateVerdict::kSegmentLimit: ++segment_limit; break;
  }
}

GateVerdict CheckScrewCongruence(const MotionPair& pair, bool metric,
                                 const ScrewGateOptions& options) {
  if (!pair.A.matrix().allFinite() || !pair.B.matrix().allFinite()) return GateVerdict::kNonFinite;
  const Eigen::Vector3d w_A = LogSO3(pair.A.linear());
  const Eigen::Vector3d w_B = LogSO3(pair.B.linear());
  const double theta_A = w_A.norm();
  const double theta_B = w_B.norm();
  if (std::abs(theta_A - theta_B) > options.max_angle_error_rad) {
    return GateVerdict::kAngleMismatch;
  }
  if (metric && std::min(theta_A, theta_B) >= options.min_angle_for_pitch_rad) {
    const double pitch_A = w_A.dot(pair.A.translation()) / theta_A;
    const double pitch_B = w_B.dot(pair.B.translation()) / theta_B;
    // An angle error of max_angle_error_rad tilts the estimated axis by up to about
    // max_angle_error_rad / theta, which moves the pitch of a long translation: allow it.
    const double theta = std::min(theta_A, theta_B);
    const double t_norm = std::max(pair.A.translation().norm(), pair.B.translation().norm());
    const double tolerance = options.max_pitch_error_m + options.max_angle_error_rad / theta * t_norm;
    // Near pi the axis sign is ambiguous (noise can flip one of the two): compare magnitudes.
    const bool near_pi = M_PI - std::max(theta_A, theta_B) < options.max_angle_error_rad;
    const double pitch_error =
        near_pi ? std::abs(std::abs(pitch_A) - std::abs(pitch_B)) : std::abs(pitch_A - pitch_B);
    if (pitch_error > tolerance) {
      return GateVerdict::kPitchMismatch;
    }
  }
  return GateVerdict::kAccepted;
}

const char* ToString(GateVerdict v) {
  switch (v) {
    case GateVerdict::kAccepted: return "accepted";
    case GateVerdict::kNonFinite: return "non-finite";
    case GateVerdict::kAngleMismatch: return "angle mismatch";
    case GateVerdict::kPitchMismatch: return "pitch mismatch";
    case GateVerdict::kSegmentLimit: return "segment limit";
  }
  return "unknown";
}

}  // namespace handeye::core
