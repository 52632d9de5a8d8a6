#pragma once

#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/point_tracker.h"

namespace handeye::vision {

/// Options of ReconstructKeyframes; Validate() is called by it.
struct ReconstructionOptions {
  /// Epipolar and PnP RANSAC threshold, and the largest reprojection error of an observation
  /// kept in the structure, pixels.
  double inlier_px = 1.5;
  /// A segment starts from a keyframe pair with at least this many triangulated points ...
  int min_init_points = 40;
  /// ... whose rays meet at a median angle of at least this, degrees.
  double min_init_parallax_deg = 1.0;
  /// A new point is triangulated only where its rays meet at this angle or more, degrees.
  double min_point_parallax_deg = 2.0;
  /// A keyframe is posed (PnP with RANSAC on the points it sees) with at least this many inliers;
  /// otherwise a new segment starts there.
  int min_pose_inliers = 20;
  /// Levenberg-Marquardt iterations of the bundle adjustment of each segment after its last
  /// keyframe (every keyframe pose and structure point, against the drift of the incremental
  /// poses); a few also run after each keyframe is added.
  int refinement_rounds = 20;
  /// Throws std::invalid_argument naming the field.
  void Validate() const;
};

/// The pose of one keyframe in its segment's world, up to the segment's scale.
struct KeyframePose {
  bool posed = false;
  int segment = -1;  ///< 0, 1, ... in keyframe order; -1 when not posed
  /// World (the segment's first keyframe's camera) in this camera; the translation in the
  /// segment's unit: the distance between the segment's first two keyframes is 1.
  Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
  int inliers = 0;                   ///< observations of structure points used for the pose
  double reprojection_rms_px = 0.0;  ///< over them
  std::string message;               ///< why not posed
};

/// What the keyframes gave.
struct Reconstruction {
  std::vector<KeyframePose> keyframes;  ///< one per input keyframe, in order
  int segments = 0;
  /// Why each segment started: "first keyframes", or why the previous one could not go on.
  std::vector<std::string> segment_reasons;
  int points = 0;  ///< structure points triangulated, over all segments
};

/// Euclidean reconstruction up to scale from point tracks at keyframes (the seed paper's
/// section 4, with OpenCV's geometry): a segment starts from a keyframe pair by the essential
/// matrix (RANSAC on undistorted normalised points), pose recovery, triangulation with
/// cheirality, reprojection and parallax checks; each later keyframe is posed by PnP with
/// RANSAC on the points it sees, so that every camera motion of a segment shares one unknown
/// scale, and new points are triangulated against the segment's earliest keyframe that saw
/// them. A keyframe that cannot be posed starts a new segment (with a new unknown scale) from
/// itself and the next keyframe. Each segment is bundle-adjusted as it grows and at its end. Keyframes are given in time order, tracks with PointTracker ids.
/// Throws std::invalid_argument for invalid options or camera.
Reconstruction ReconstructKeyframes(const std::vector<std::vector<Track>>& keyframes,
                                    const CameraModel& camera,
                                    const ReconstructionOptions& options = {});

}  // namespace handeye::vision
