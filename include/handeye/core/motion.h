#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

namespace handeye::core {

/// Where the camera is mounted (docs/architecture.md, "Frames and units").
enum class Setup {
  kEyeInHand,  ///< camera on the flange; unknown T_ee_cam; target fixed in the base frame
  kEyeToHand,  ///< camera fixed in the base frame; unknown T_base_cam; target on the flange
};

/// One synchronised observation: the robot pose and the camera pose at the same instant.
struct Station {
  int64_t utime = 0;                                         ///< microseconds
  Eigen::Isometry3d T_base_ee = Eigen::Isometry3d::Identity();  ///< flange in robot base
  Eigen::Isometry3d T_cam_ref = Eigen::Isometry3d::Identity();  ///< target (or SfM world) in camera
  int segment = 0;  ///< scale segment: stations of one SfM track share one unknown scale
  /// The shape of the covariance of T_cam_ref's error per unit image-noise variance (px^2):
  /// rows and columns [rotation (rad), translation (camera units)] of the perturbation
  /// (R Exp(n), t + n_t), as the detector's pose fit gives it ((J^T J)^-1 of its reprojection
  /// Jacobian). Zero when not known; the refinement then models the camera noise as isotropic
  /// (RefinementOptions::noise).
  Eigen::Matrix<double, 6, 6> camera_covariance = Eigen::Matrix<double, 6, 6>::Zero();
};

/// The joint covariance of the camera poses of several stations whose errors are correlated:
/// poses from one reconstruction (a segment's bundle adjustment), which all rest on the same
/// structure points. Per station [rotation (rad); translation (camera units)] of the
/// perturbation (R Exp(n), t + n_t) of T_cam_ref, as Station::camera_covariance, but
/// absolute (the image noise included), rows and columns 6 per station in `utimes` order.
struct CameraPoseCovariance {
  std::vector<int64_t> utimes;  ///< the stations it covers, by Station::utime
  Eigen::MatrixXd covariance;   ///< 6 utimes.size() square
  /// The covariance is the measurement model's, right to first order (image errors
  /// independent from view to view, as a target's corners detected afresh in each): when
  /// every joint covariance given says so, the refinement weights the stations by them
  /// (generalised least squares; RefineHandEye). Otherwise (a
  /// covariance estimated from the data, as the track-clustered one of tracked points, too
  /// noisy to weight by) only the refinement's covariance uses it.
  bool weights_fit = false;
};

/// A pair of motions for A X = X B.
///
/// Eye-in-hand: A = T_base_ee(i)^-1 T_base_ee(j), B = T_cam_ref(i) T_cam_ref(j)^-1, X = T_ee_cam.
/// Eye-to-hand: the same with T_base_ee replaced by T_ee_base, and X = T_base_cam: the
/// constant of the chain is then T_ee_ref instead of T_base_ref.
/// In unknown-scale mode the translation of B is in the (arbitrary) unit of its segment.
struct MotionPair {
  Eigen::Isometry3d A = Eigen::Isometry3d::Identity();  ///< hand motion, metres
  Eigen::Isometry3d B = Eigen::Isometry3d::Identity();  ///< camera motion
  int segment = 0;
};

/// Which station pairs to form.
enum class PairPolicy {
  kAll,          ///< every (i, j) with i < j in the same segment: n (n - 1) / 2 pairs
  kConsecutive,  ///< (i, i + 1) in the same segment
};

/// The hand pose of a station as the solver sees it: T_base_ee (eye-in-hand) or T_ee_base.
Eigen::Isometry3d HandPose(Setup setup, const Eigen::Isometry3d& T_base_ee);

/// The motion pair between stations i and j (see MotionPair for the convention).
MotionPair MakePair(Setup setup, const Station& i, const Station& j);

/// Pairs of `stations` by `policy`; stations of different segments are never paired.
std::vector<MotionPair> MakePairs(Setup setup, const std::vector<Station>& stations,
                                  PairPolicy policy);

}  // namespace handeye::core
