#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "handeye/core/lie.h"
#include "handeye/core/motion.h"

namespace handeye::core {

/// Per-pose measurement noise (1 sigma), used to weight the station residuals. Only the
/// ratios between the four numbers matter for the estimate; the overall level is re-estimated
/// from the residuals for the covariance.
struct PoseNoise {
  double robot_rot_rad = 0.001;
  double robot_trans_m = 0.001;
  double camera_rot_rad = 0.002;
  double camera_trans_m = 0.005;
};

struct RefinementOptions {
  enum class Loss { kNone, kHuber, kCauchy };
  Loss loss = Loss::kHuber;
  /// Robust-loss threshold on the whitened residual norm (in sigmas).
  double loss_scale = 3.0;
  int max_iterations = 50;
  /// Stops when the relative cost decrease and the step norm fall below this.
  double tolerance = 1e-10;
  PoseNoise noise;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// Maximum-likelihood refinement of the hand-eye transform over stations.
///
/// Unknowns: X (T_ee_cam or T_base_cam), Z (T_base_ref or T_ee_ref) on SE(3) x SE(3), and in
/// unknown-scale mode one scale per segment (metres per camera unit). Model, per station i
/// with hand pose H_i = HandPose(setup, T_base_ee(i)) and camera pose C_i = T_cam_ref(i):
/// C_i = X^-1 H_i^-1 Z, with C_i's translation multiplied by the segment's scale. The
/// residual of station i is the camera-pose error on SO(3) x R^3, whitened by the camera
/// noise plus the robot noise propagated through the chain (the linearised marginal of the
/// robot pose), and passed through the robust loss. Gauss-Newton / Levenberg-Marquardt with
/// analytic Jacobians, seeded by a linear solution.
struct RefinementResult {
  enum class Status { kConverged, kMaxIterations, kFailed };
  Status status = Status::kFailed;
  std::string message;
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d Z = Eigen::Isometry3d::Identity();
  std::vector<double> scales;  ///< per segment (segment-id order); empty in metric mode
  /// Covariance of X's right perturbation X Exp(d), d = [omega; v] (rad, m).
  Matrix6d covariance = Matrix6d::Zero();
  double rotation_deg_rms = 0.0;    ///< camera-pose rotation residual over stations
  double translation_m_rms = 0.0;   ///< camera-pose translation residual over stations, metres
  int iterations = 0;
  int outliers = 0;  ///< stations whose robust weight fell below 0.5
  double initial_cost = 0.0;
  double final_cost = 0.0;
  bool usable() const { return status != Status::kFailed; }
};

/// Refines X from `stations`, starting at X0 (and scales0 per segment in unknown-scale mode;
/// pass an empty vector in metric mode). Needs at least 3 stations. Never throws on numerical
/// outcomes; a failure is reported in the result.
RefinementResult RefineHandEye(const std::vector<Station>& stations, Setup setup,
                               const Eigen::Isometry3d& X0, const std::vector<double>& scales0,
                               const RefinementOptions& options);

}  // namespace handeye::core
