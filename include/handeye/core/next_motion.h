#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "handeye/core/calibration.h"
#include "handeye/core/lie.h"
#include "handeye/core/motion.h"
#include "handeye/core/refinement.h"

namespace handeye::core {

/// Which motions AdviseNextMotion tries.
struct MotionAdviceOptions {
  /// Largest rotation of a candidate motion, rad.
  double max_angle_rad = 30.0 * M_PI / 180.0;
  /// Candidate angles as fractions of max_angle_rad, each in (0, 1].
  std::vector<double> angle_fractions = {0.25, 0.5, 0.75, 1.0};
  /// Candidate axes: this many points of a Fibonacci lattice on the whole unit sphere, so
  /// that both senses of rotation about a line are tried.
  int axes = 128;
  /// The smallest candidate angle whose reduction of the worst ratio is at least this
  /// fraction of the best reduction over all angles is advised.
  double good_enough = 0.9;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// The advised next motion. Ratios are predicted 1-sigma errors over their status bounds
/// (WorstStdRatio): at most 1 is what the status test calls determined.
struct MotionAdvice {
  /// The advised motion reduces the worst ratio by more than 1 %; otherwise axis_ee is zero
  /// and angle_rad 0.
  bool useful = false;
  /// Unit rotation axis in the end-effector frame of the station the motion starts from.
  Eigen::Vector3d axis_ee = Eigen::Vector3d::Zero();
  double angle_rad = 0.0;
  double worst_ratio_now = 0.0;
  /// With the advised station added (with the best candidate's when not useful).
  double worst_ratio_after = 0.0;
};

/// The larger of the two ratios the status test judges (CalibrateStations, step 4):
/// sqrt(trace of the rotation block of `covariance`) / bounds.max_rotation_std_rad and
/// sqrt(trace of the translation block) / (bounds.max_translation_std_fraction *
/// camera_distance), with camera_distance the RMS |t_cam_ref| of the stations. Infinity
/// when a block is not finite or has a negative trace.
double WorstStdRatio(const Matrix6d& covariance, const StatusBounds& bounds,
                     double camera_distance);

/// Information matrix of X's right perturbation X Exp(d), d = [omega; v] in the camera
/// frame (the perturbation of the refinement's published covariance), predicted from the
/// stations `used` at X and the noise model, with Z eliminated.
///
/// Model: the refinement's, linearised (EvaluateStationResidual): station k's residual is
/// r_k = J_X,k d + J_Z,k z + n_k with n_k ~ N(0, S_k), S_k the camera noise plus the robot
/// noise propagated through the chain (lever arm of the target included). The normal matrix
/// over (d, z) is N = sum_k F_k^T S_k^-1 F_k, F_k = [J_X,k J_Z,k]; the information on d is
/// its Schur complement N_dd - N_dz N_zz^-1 N_zd, whose inverse is the refinement's covariance
/// without the variance factor (about 1 with estimated noise) and the robust weights.
/// Z is the chordal mean of H_k X C_k over the stations. Camera translations are taken as
/// metric (known scale; in unknown-scale mode scale them first); scales are not unknowns.
/// Only the used stations of the segment of used.back() count: each segment has its own
/// reference frame (in metric mode every station is in segment 0).
///
/// Relation to the pairs of A X = X B: eliminating z between stations i and j leaves the
/// residual of X^-1 A X B^-1, B = C_i C_j^-1 the camera motion (both setups, motion.h). With
/// X' = X Exp(d) and X^-1 A X = B: X'^-1 A X' B^-1 = Exp(-d) B Exp(d) B^-1
/// = Exp(-d) Exp(Ad_B d) ~ Exp((Ad_B - I) d), Ad_B = [[R_B, 0], [[t_B]x R_B, R_B]], so one
/// pair leaves unseen the kernel of Ad_B - I (rotation about and translation along B's screw
/// axis). The stations are summed rather than all n (n - 1) / 2 pairs with a fixed weight:
/// the pairs share the stations' noise, and their sum would overstate the information by a
/// factor that grows with n (n / 2 in the scalar analogue).
///
/// Cost O(|used|). Throws std::invalid_argument when X, a used station's poses or the noise
/// are invalid (noise as RefinementOptions::Validate requires); a used index out of range is a
/// caller bug (HANDEYE_CHECK).
Matrix6d HandEyeInformation(const std::vector<Station>& stations, const std::vector<int>& used,
                            Setup setup, const Eigen::Isometry3d& X, const PoseNoise& noise);

/// The flange pose T_base_ee after the end effector of `from` rotates by angle_rad about the
/// unit axis axis_ee (end-effector frame) through the target centre, the origin of the
/// target frame: q = X p in the end-effector frame for eye-in-hand (p = translation of
/// from.T_cam_ref), q = T_base_ee^-1 X p for eye-to-hand. T_base_ee' = T_base_ee M with
/// M = Trans(q) Rot(axis_ee, angle_rad) Trans(-q). The target centre stays where the camera
/// saw it: eye-in-hand, the camera orbits it, C' = X^-1 M^-1 X C; eye-to-hand (camera fixed,
/// target on the flange), the target turns about its centre, C' = C Z^-1 M Z with
/// Z = T_ee_ref = T_base_ee^-1 X C. In both, C' = X^-1 H'^-1 H X C and the pair's
/// B = C C'^-1 = X^-1 A X, H = HandPose(setup, T_base_ee).
Eigen::Isometry3d OrbitHandPose(const Station& from, Setup setup, const Eigen::Isometry3d& X,
                                const Eigen::Vector3d& axis_ee, double angle_rad);

/// Which motion to make next to shrink the predicted error of X fastest.
///
/// Lambda = HandEyeInformation of `used` plus a prior of 1e-6 of the bounds' information
/// (variance (1e3 bound)^2 per component) so that it inverts when the motions so far leave
/// directions unseen. Candidates start from used.back() (the newest when `used` is in time
/// order): every axis of the Fibonacci lattice times every angle, the station moved by
/// OrbitHandPose, its camera pose predicted from X (the target centre keeps its camera
/// coordinates). A candidate adds its station's block to N, which couples it with every used
/// station through Z. Score: WorstStdRatio of Lambda^-1, camera distance the RMS |t_cam_ref|
/// of the used stations (with the candidate after). The advice is, among the angles, the
/// smallest whose best axis achieves at least good_enough of the best reduction, with that
/// axis.
///
/// Pass the calibration's X, used and noise (Calibration::solution.X, used, noise). Robot
/// reach and joint limits are not considered. Cost O(|used|) to accumulate, then O(1) per
/// candidate (axes x angles linearisations and 6x6 factorisations). With no used station the
/// advice is not useful. Throws std::invalid_argument when options, bounds, X, the noise or
/// a used station are invalid; a used index out of range is a caller bug (HANDEYE_CHECK).
MotionAdvice AdviseNextMotion(const std::vector<Station>& stations, const std::vector<int>& used,
                              Setup setup, const Eigen::Isometry3d& X, const PoseNoise& noise,
                              const StatusBounds& bounds, const MotionAdviceOptions& options);

}  // namespace handeye::core
