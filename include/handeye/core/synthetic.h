#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/motion.h"

namespace handeye::core {

/// Ranges and noise of the OpenCV calibrateHandEye regression protocol
/// (modules/calib3d/test/test_calibration_hand_eye.cpp), in radians and metres.
struct ProtocolOptions {
  int stations = 10;
  Setup setup = Setup::kEyeInHand;
  double gripper_min_angle_rad = 5.0 * M_PI / 180.0;
  double gripper_max_angle_rad = 45.0 * M_PI / 180.0;
  double gripper_min_trans_m = 0.5;
  double gripper_max_trans_m = 1.5;
  double x_min_angle_rad = 10.0 * M_PI / 180.0;
  double x_max_angle_rad = 50.0 * M_PI / 180.0;
  double x_min_trans_m = 0.05;
  double x_max_trans_m = 0.5;
  double target_min_angle_rad = 5.0 * M_PI / 180.0;
  double target_max_angle_rad = 85.0 * M_PI / 180.0;
  double target_min_trans_m = 0.5;
  double target_max_trans_m = 3.5;
  /// Gaussian noise (1 sigma) on each Rodrigues component and each translation component.
  double camera_rot_noise_rad = 0.002;
  double camera_trans_noise_m = 0.005;
  double robot_rot_noise_rad = 0.001;
  double robot_trans_noise_m = 0.001;
  /// Multiplies all four noise levels.
  double noise_scale = 1.0;
};

/// A synthetic data set with its ground truth.
struct SyntheticDataset {
  Setup setup = Setup::kEyeInHand;
  std::vector<Station> stations;  ///< what a user would measure (noisy)
  std::vector<Station> truth;     ///< the same stations without noise
  /// T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand).
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  /// The constant of the chain: T_base_ref (eye-in-hand) or T_ee_ref (eye-to-hand).
  Eigen::Isometry3d Z = Eigen::Isometry3d::Identity();
};

/// Random pose as the OpenCV protocol draws it: angle U(min, max) with a random sign about
/// the normalised U(-1, 1)^3 axis; each translation component +-U(min_t, max_t).
Eigen::Isometry3d RandomProtocolPose(uint64_t* state, double min_angle, double max_angle,
                                     double min_t, double max_t);

/// Draws X, Z and `stations` hand poses by the protocol and builds the camera poses from
/// H_i X C_i = Z, then adds the noise. Deterministic in `seed`.
SyntheticDataset MakeProtocolDataset(const ProtocolOptions& options, uint64_t seed);

/// The motion families of the paper's Table 1, for tests and demos.
enum class MotionFamily {
  kGeneral,          ///< rotations about random axes with translations
  kPureTranslation,  ///< hand translates only
  kPureRotation,     ///< hand rotates about random axes through the flange origin
  kSingleAxis,       ///< every hand rotation about one fixed axis (planar motion), with translations
};

struct FamilyOptions {
  MotionFamily family = MotionFamily::kGeneral;
  Setup setup = Setup::kEyeInHand;
  int stations = 10;
  double max_angle_rad = 0.6;
  double max_trans_m = 0.3;
  /// For kSingleAxis: the common axis in the hand (ee or base) frame.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double rot_noise_rad = 0.0;
  double trans_noise_m = 0.0;
  /// Unknown-scale data: camera translations are divided by this (metres per camera unit).
  double camera_unit_m = 1.0;
};

/// Stations of the given family around a random X and Z. Deterministic in `seed`.
SyntheticDataset MakeFamilyDataset(const FamilyOptions& options, uint64_t seed);

/// Deterministic generator used by the synthetic data (SplitMix64): uniform in [0, 1).
double Uniform01(uint64_t* state);
/// Standard normal draw (Box-Muller on Uniform01).
double StandardNormal(uint64_t* state);

}  // namespace handeye::core
