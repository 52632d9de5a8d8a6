#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/motion.h"

namespace handeye::robot {

/// Pose between T0 (alpha = 0) and T1 (alpha = 1): rotation along the shortest geodesic of
/// SO(3) (SLERP, R0 Exp(alpha Log(R0^T R1))), translation linearly. Both poses map the same
/// child frame into the same parent frame. Exact for a constant angular velocity about a fixed
/// axis with a linear translation, as long as the rotation between T0 and T1 is below pi.
/// A relative rotation of exactly pi has two shortest paths; either may be taken.
/// alpha outside [0, 1] extrapolates along the same path.
Eigen::Isometry3d InterpolatePose(const Eigen::Isometry3d& T0, const Eigen::Isometry3d& T1,
                                  double alpha);

/// A flange pose reported by the robot.
struct RobotSample {
  int64_t utime = 0;                                            ///< microseconds, robot clock
  Eigen::Isometry3d T_base_ee = Eigen::Isometry3d::Identity();  ///< flange in robot base
};

/// A camera pose measurement (target or SfM world in the camera).
struct CameraSample {
  int64_t utime = 0;                                            ///< microseconds, camera clock
  Eigen::Isometry3d T_cam_ref = Eigen::Isometry3d::Identity();  ///< ref in camera
};

struct AssociationOptions {
  /// Added to every camera stamp to express it on the robot clock, microseconds.
  int64_t time_offset_us = 0;
  /// Largest distance (microseconds) from the shifted camera stamp to either robot neighbour
  /// used for interpolation; farther neighbours mean the robot stream has a gap.
  int64_t max_dt_us = 20'000;
  /// Throws std::invalid_argument naming the offending field (max_dt_us < 0).
  void Validate() const;
};

/// Stations built from camera samples, and how many camera samples were dropped and why.
struct AssociationResult {
  /// One per kept camera sample, in camera-sample order; utime is the shifted camera stamp
  /// (robot clock), segment 0.
  std::vector<core::Station> stations;
  int64_t dropped_before_first = 0;  ///< shifted stamp earlier than the first robot sample
  int64_t dropped_after_last = 0;    ///< shifted stamp later than the last robot sample
  int64_t dropped_gap = 0;           ///< a robot neighbour farther than max_dt_us
  int64_t dropped() const { return dropped_before_first + dropped_after_last + dropped_gap; }
};

/// Pairs every camera sample with the robot pose interpolated at its stamp plus
/// options.time_offset_us. A robot sample with exactly that stamp is used as is; otherwise
/// the samples just before and just after are interpolated with InterpolatePose, provided
/// both lie within options.max_dt_us of the stamp. Camera samples need not be sorted.
/// Precondition (checked; a violation aborts): robot samples sorted by non-decreasing utime.
/// Call options.Validate() once at start; a negative max_dt_us would keep exact matches only.
AssociationResult AssociateByTime(const std::vector<RobotSample>& robot,
                                  const std::vector<CameraSample>& camera,
                                  const AssociationOptions& options);

}  // namespace handeye::robot
