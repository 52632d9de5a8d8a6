#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "handeye/core/lie.h"
#include "handeye/core/motion.h"

namespace handeye::core {

/// Per-pose measurement noise (1 sigma), used to weight the station residuals. Rotation noise
/// is modelled as isotropic in the tangent space (R Exp(n), n ~ N(0, sigma^2 I)); noise added
/// to Rodrigues components, as in the OpenCV protocol, is close to that for angles well below
/// pi. Translation noise is isotropic in the pose's parent frame, in the robot poses' length
/// unit (the _m names: metres when the poses are in metres); camera_trans_m is in that unit
/// also in unknown-scale mode. With estimate_noise (the default) these are a prior: only the
/// ratio of the two rotation and of the two translation components is used, and only where
/// the residuals cannot tell them apart; a zero component stays zero.
struct PoseNoise {
  double robot_rot_rad = 0.001;
  double robot_trans_m = 0.001;
  double camera_rot_rad = 0.002;
  double camera_trans_m = 0.005;
  /// Image noise (px) of detections whose stations carry Station::camera_covariance: their
  /// camera term is camera_pixel_sigma^2 times that shape instead of the isotropic
  /// camera_rot_rad and camera_trans_m. In a result: 0 when the stations had no shapes;
  /// otherwise the estimate, with camera_rot_rad and camera_trans_m the RMS per-axis camera
  /// rotation and translation sigma it implies over the stations.
  double camera_pixel_sigma = 0.3;
};

struct RefinementOptions {
  enum class Loss { kNone, kHuber, kCauchy };
  Loss loss = Loss::kHuber;
  /// Robust-loss threshold in sigmas on the RMS component of the whitened 6-vector residual,
  /// sqrt(|r_w|^2 / 6): the loss departs from least squares where |r_w|^2 > 6 loss_scale^2.
  double loss_scale = 3.0;
  /// Estimate the noise components from the residuals (variance components by Fisher
  /// scoring, alternated with the minimisation) instead of trusting `noise`: the weighting and
  /// the covariance then follow the data, whatever their length unit and noise ratio. What
  /// the residuals determine: the rotation and the translation level, and robot against
  /// camera rotation noise through the lever arm of the target when the stations vary it;
  /// robot and camera translation noise are never told apart and keep the ratio of `noise`.
  bool estimate_noise = true;
  /// Levenberg-Marquardt iterations in all, over the rounds of noise estimation.
  int max_iterations = 100;
  /// With estimate_noise: rounds of minimisation, each followed by a noise estimate from its
  /// residuals, until the variances settle (0.1 % relative change) or this many rounds ran.
  int max_noise_rounds = 8;
  /// Stops when the relative cost decrease and the step, each parameter measured in the
  /// square root of its normal-matrix diagonal (so free of units), fall below this.
  double tolerance = 1e-4;
  PoseNoise noise;
  /// With estimate_noise: where the estimation starts, instead of `noise` rescaled to the
  /// residuals at the seed; a previous fit's estimate on nearly the same stations saves
  /// rounds. The robot/camera ratios the prior holds stay those of `noise`.
  std::optional<PoseNoise> initial_noise;
  /// With joint camera-pose covariances that weight the fit (CameraPoseCovariance::
  /// weights_fit): follow the per-station minimum with the generalised least-squares steps
  /// (RefineHandEye). The station screening's fits do not: its test whitens each station on
  /// its own, and a fit weighted by the joint covariance moves the reference frames along the
  /// errors the stations share, which that test would take for a bad station.
  bool generalised = true;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// Maximum-likelihood refinement of the hand-eye transform over stations.
///
/// Unknowns: X (T_ee_cam or T_base_cam), Z (T_base_ref or T_ee_ref) on SE(3) x SE(3), and in
/// unknown-scale mode one scale per segment (metres per camera unit) and one Z per segment
/// (each reconstruction segment has its own world frame). Model, per station i with hand pose
/// H_i = HandPose(setup, T_base_ee(i)) and camera pose C_i = T_cam_ref(i): C_i = X^-1 H_i^-1 Z,
/// with Z and the scale those of the station's segment and C_i's translation multiplied by
/// the scale. The
/// residual of station i is the camera-pose error on SO(3) x R^3,
/// r_i = [Log(R_C^T R_meas); scale t_meas - t_C], whitened by its covariance S_i = camera
/// noise plus the robot noise propagated through the chain (the linearised marginal of the
/// robot pose; with the target metres away, robot rotation noise dominates the camera
/// translation error), and passed through the robust loss: cost = sum_i rho(r_i^T S_i^-1 r_i).
/// Levenberg-Marquardt with analytic Jacobians and IRLS weights; S_i is re-evaluated at every
/// accepted step and held fixed within a step (its derivative, the log-det term of the exact
/// likelihood, is neglected). X and Z are updated on the right, (R Exp(w), t + R v).
/// Per iteration O(n) with fixed-size blocks and no heap allocation.
struct RefinementResult {
  enum class Status { kConverged, kMaxIterations, kFailed };
  Status status = Status::kFailed;
  std::string message;
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d Z = Eigen::Isometry3d::Identity();  ///< Zs.front()
  /// The reference frames: one in metric mode, one per segment (segment-id order) otherwise.
  std::vector<Eigen::Isometry3d> Zs;
  std::vector<double> scales;  ///< per segment (segment-id order); empty in metric mode
  /// 1-sigma of each scale, from the same inverse normal matrix as covariance (with joint
  /// covariances, the sandwich's or the weighted fit's: in their gauge, whose scale direction
  /// is projected out, not in the reconstruction's unit baseline, so only a rough figure; the
  /// weighted fit's is the smaller, since along that direction its C holds robot noise only).
  std::vector<double> scale_stddevs;
  /// Covariance of X's right perturbation X Exp(d), d = [omega; v] (rad, m): the X block of
  /// the inverse normal matrix over (X, the Zs, scales), times the variance factor
  /// sum(w_i |r_w,i|^2) / (6 n - RefinementParameters(n_scales)). With joint camera-pose
  /// covariances that weight the fit (CameraPoseCovariance::weights_fit) and a weighted fit
  /// that settled, the X block of (J^T C^-1 J)^-1 times max(1, correlated_variance_factor)
  /// instead, C the residuals' joint covariance (see RefineHandEye). With other joint
  /// camera-pose covariances (RefineHandEye's `correlated`), or a weighted fit that did not
  /// settle, the sandwich N^-1 M N^-1 instead: N the normal matrix, M the covariance of the gradient that the measurement errors cause (the
  /// robot noise per station as fitted, the camera errors as the joint covariances say for
  /// the stations they cover, scaled by correlated_variance_factor, the fitted camera noise
  /// for the others).
  Matrix6d covariance = Matrix6d::Zero();
  /// Stations whose camera error came from a joint covariance (0 without them).
  int correlated_stations = 0;
  /// With joint covariances: the residuals' misfit against their joint covariance (the robot
  /// noise as fitted, the joint covariances, the fitted camera noise for stations none
  /// covers): the generalised least-squares residual of the linearised fit, whitened, squared,
  /// per degree of freedom (6 n minus the parameters). Chi-square over its degrees of freedom
  /// when that covariance is right, whatever the reconstruction's gauge (about 1; the robot
  /// noise is fitted to the same residuals); above, the camera errors are larger than the
  /// reconstruction's noise model says, and the joint covariances (in the sandwich) or the
  /// whole inverse (of the weighted fit) are scaled by it. NaN when
  /// the residuals' joint covariance is singular or no degree of freedom is left (the sigma
  /// is then not scaled, and core::CalibrateStations reports partial); 1 without joint
  /// covariances.
  double correlated_variance_factor = 1.0;
  double rotation_deg_rms = 0.0;    ///< camera-pose rotation residual over stations
  double translation_m_rms = 0.0;   ///< camera-pose translation residual over stations, metres
  /// The noise model of the final weighting: estimated (RefinementOptions::estimate_noise) or
  /// as given; translation components in the poses' length unit.
  PoseNoise noise;
  int noise_rounds = 0;
  int iterations = 0;
  int outliers = 0;  ///< stations whose robust weight fell below 0.5
  /// sum_i rho(|r_w,i|^2) at the seed and at the solution (rho: the robust loss, identity for
  /// kNone); about 6 n - RefinementParameters(n_scales) when the stated noise is right. After
  /// a weighted fit (RefineHandEye) the per-station cost at its point, so somewhat above the
  /// per-station minimum.
  double initial_cost = 0.0;
  double final_cost = 0.0;
  bool usable() const { return status != Status::kFailed; }
};

/// Stations a segment needs in unknown-scale mode for its scale and reference frame to be
/// fitted with margin (CalibrateStations and the targetless stations leave out thinner ones).
inline constexpr int kMinSegmentStations = 3;

/// The parameters RefineHandEye fits: X and one Z (12) in metric mode (num_scales 0), X and a
/// Z and a scale per segment (6 + 7 num_scales) otherwise.
inline int RefinementParameters(int num_scales) { return num_scales == 0 ? 12 : 6 + 7 * num_scales; }

/// Refines X from `stations`, starting at X0 (and scales0 per segment in unknown-scale mode;
/// pass an empty vector in metric mode). Z starts at the chordal mean of H_i X0 C_i. Needs at
/// least 3 stations. `correlated`: joint covariances of camera poses (matched to the stations
/// by utime; stations not among them, and covered stations not given, are left out of them).
/// When every one of them weights the fit (CameraPoseCovariance::weights_fit), the minimum of
/// the per-station cost is followed by Gauss-Newton steps on the generalised least-squares
/// cost r^T C^-1 r, r the stacked residuals and C their joint covariance (each station's robot
/// part, the joint camera covariances, the fitted camera noise for stations none covers, each
/// station's rows scaled by 1 / sqrt of its robust weight): errors common to the stations are
/// then not taken for X's (on a chessboard's corners reconstructed without its model, the
/// translation error falls 1.4 to 4.4 times over four trajectories). C is held at the
/// per-station minimum during the steps; a step that does not lower the cost is halved; when
/// the steps do not settle (the decrease they predict below 1e-10 of the cost within 10
/// steps) the per-station fit and its sandwich are reported instead. The noise is estimated
/// in the per-station rounds, so part of the shared camera error goes into the robot noise,
/// which C then holds besides the joint covariance: conservative (on the calibration test's
/// shared errors the NEES averages 4.5, against 6). Otherwise only the covariance uses them. Never throws on numerical outcomes; a failure (too few
/// stations, non-finite input, scales0 not matching the segments, singular normal matrix) is
/// reported in the result. Throws std::invalid_argument when options.Validate() does, or when
/// a joint covariance is not finite or not 6 utimes square. A stamp in two joint covariances,
/// or two covered stations with one stamp, leave the covariance as without them (and
/// correlated_stations 0).
RefinementResult RefineHandEye(const std::vector<Station>& stations, Setup setup,
                               const Eigen::Isometry3d& X0, const std::vector<double>& scales0,
                               const RefinementOptions& options,
                               const std::vector<CameraPoseCovariance>& correlated = {});

/// One station's residual with its Jacobians and covariance exactly as RefineHandEye uses
/// them; for tests and per-station diagnostics. Perturbations: X and Z on the right,
/// (R Exp(w), t + R v), which is X Exp(d) to first order; the measured poses as
/// (R Exp(w), t + v), translation in the parent frame (camera units for T_cam_ref).
struct StationResidual {
  /// [Log(R_C^T R_meas) (rad); scale * t_meas - t_C (m)] with C = X^-1 H^-1 Z predicted.
  Vector6d residual = Vector6d::Zero();
  Matrix6d J_X = Matrix6d::Zero();
  Matrix6d J_Z = Matrix6d::Zero();
  Vector6d J_scale = Vector6d::Zero();
  Matrix6d J_robot = Matrix6d::Zero();   ///< wrt the measured T_base_ee
  Matrix6d J_camera = Matrix6d::Zero();  ///< wrt the measured T_cam_ref
  /// J_robot S_robot J_robot^T + J_camera S_camera J_camera^T with S diagonal from `noise`
  /// (camera translation sigma camera_trans_m / scale in camera units).
  Matrix6d covariance = Matrix6d::Zero();
};

/// Evaluates StationResidual at (X, Z, scale); scale is 1 in metric mode.
StationResidual EvaluateStationResidual(const Station& station, Setup setup,
                                        const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z,
                                        double scale, const PoseNoise& noise);

}  // namespace handeye::core
