#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/point_tracker.h"

namespace handeye::vision {

/// Options of IncrementalReconstruction and ReconstructKeyframes; Validate() is called by them.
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
  /// Keyframes that the few iterations after each new keyframe move: the newest this many of
  /// the segment, the older ones held (they keep the gauge and anchor the scale), so that a
  /// keyframe costs the same however long the segment has grown (the daemon's case); 0: every
  /// keyframe of the segment (the offline default). The bundle adjustment at a segment's end
  /// always moves every keyframe.
  int window_keyframes = 0;
  /// Keyframes kept: beyond this the oldest is forgotten (its observations, pose and result
  /// entry, and the structure points only it and older ones saw), so that a reconstruction
  /// that runs for weeks holds a bounded amount; 0: all (the offline default). At least 4 and
  /// window_keyframes + 2.
  int max_keyframes = 0;
  /// Compute each segment's PoseCovariance when its whole bundle adjustment has run (its end,
  /// Finish, UpdateCovariance): a Cholesky factorisation cubic in the segment's keyframes
  /// (about 0.3 s at 200), and the track-clustered sandwich, quadratic in them and linear in
  /// the tracks.
  bool pose_covariance = true;
  /// The points are found afresh in every keyframe (a target's detected corners, matched by
  /// index), so their errors are independent from keyframe to keyframe: the PoseCovariance is
  /// the independent-error model sigma^2 S^+ alone. Otherwise (tracked points, whose errors
  /// drift along the track) it is the track-clustered sandwich with its floor.
  bool independent_errors = false;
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

/// The joint covariance of one segment's keyframe poses, from its bundle adjustment: every pose
/// rests on the same structure points, so their errors are correlated, which a per-keyframe
/// figure cannot say. It does not assume the image errors independent either: a track's errors
/// drift from keyframe to keyframe (the tracker carries them from frame to frame), so the
/// covariance is (unless ReconstructionOptions::independent_errors) the sandwich clustered by
/// track (each track's gradient over the poses, its outer products summed) plus, as a floor,
/// the independent-error model sigma^2 S^+ (S the reduced camera system) weighted by
/// unknowns / (unknowns + tracks): with few tracks the sandwich alone is noisy, or singular.
/// So it may overstate the variance by that weight (at most twice) when the errors are
/// independent. sigma is the adjustment's own, estimated from its residuals.
/// Gauge: the segment's first keyframe is held (its rows are zero) and the scale direction,
/// which the images cannot see, is projected out; a hand-eye fit that solves for the segment's
/// world frame and scale is blind to both.
struct PoseCovariance {
  int segment = -1;
  std::vector<int> keyframes;  ///< the keyframes it covers (indices as in Reconstruction), ascending
  /// 6 keyframes.size() square; per keyframe [rotation (rad); translation (the segment's
  /// unit)] of the perturbation (R Exp(n), t + n_t) of T_cam_world, as core::Station's
  /// camera_covariance (but absolute, not per px^2).
  Eigen::MatrixXd covariance;
  double pixel_sigma = 0.0;  ///< the image noise it assumes (1 sigma), pixels
  /// The independent-error model alone (ReconstructionOptions::independent_errors), not the
  /// track-clustered estimate.
  bool independent_errors = false;
};

/// What the keyframes gave.
struct Reconstruction {
  /// One per keyframe kept, in order: keyframes[i] is keyframe first_keyframe + i.
  std::vector<KeyframePose> keyframes;
  int first_keyframe = 0;  ///< keyframes before it were forgotten (max_keyframes)
  int segments = 0;
  /// Why each segment started: "first keyframes", or why the previous one could not go on.
  std::vector<std::string> segment_reasons;
  int points = 0;  ///< structure points triangulated, over all segments
  /// One per segment whose bundle adjustment has run whole (a closed segment, the open one
  /// after Finish or UpdateCovariance), in segment order; forgotten keyframes leave theirs.
  std::vector<PoseCovariance> covariances;
};

/// Euclidean reconstruction up to scale from point tracks, one keyframe at a time (the seed
/// paper's section 4, with OpenCV's geometry): a segment starts from a keyframe pair by the
/// essential matrix (RANSAC on undistorted normalised points), pose recovery, triangulation
/// with cheirality, reprojection and parallax checks; the pair is the earliest keyframe not in
/// a segment and the first of the next four that gives enough points with enough parallax
/// (tried as they arrive; a keyframe that pairs with none of them is left out). Each later
/// keyframe is posed by PnP with RANSAC on the points it sees, so that every camera motion of
/// a segment shares one unknown scale, new points are triangulated against the segment's
/// earliest keyframe that saw them, and a few bundle-adjustment iterations follow (over the
/// newest window_keyframes). A keyframe that cannot be posed closes the segment (bundle-adjusted
/// whole) and waits to start a new one, with a new unknown scale. result() holds every
/// keyframe added: the open segment's poses as they are now (later keyframes still move
/// them), a keyframe waiting to start a segment not posed with an empty message. Not
/// thread-safe; movable.
class IncrementalReconstruction {
 public:
  /// Throws std::invalid_argument for invalid options or camera.
  explicit IncrementalReconstruction(const CameraModel& camera, const ReconstructionOptions& options = {});
  ~IncrementalReconstruction();
  IncrementalReconstruction(IncrementalReconstruction&&) noexcept;
  IncrementalReconstruction& operator=(IncrementalReconstruction&&) noexcept;

  /// Adds the next keyframe (tracks with PointTracker ids; keyframes in time order). Returns
  /// its index (0 for the first; result().keyframes[index - result().first_keyframe]).
  int Add(const std::vector<Track>& tracks);
  /// Bundle-adjusts the open segment over all its keyframes (refinement_rounds), as its end
  /// would; the keyframes still waiting for a segment are said not to start one. Adding more
  /// keyframes afterwards goes on from there.
  void Finish();
  /// The open segment's PoseCovariance into result().covariances, at its current poses (with
  /// window_keyframes, the windowed adjustment's), when options.pose_covariance: one pass
  /// over its observations and the inverse of its reduced camera system, O(keyframes^3). A
  /// segment whose poses the points do not all hold gets none.
  void UpdateCovariance();
  const Reconstruction& result() const;
  /// Keyframes added so far (kept or forgotten).
  int keyframes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The keyframes (time order) through an IncrementalReconstruction, then Finish(): what the
/// offline calibration uses. Throws std::invalid_argument for invalid options or camera.
Reconstruction ReconstructKeyframes(const std::vector<std::vector<Track>>& keyframes,
                                    const CameraModel& camera,
                                    const ReconstructionOptions& options = {});

}  // namespace handeye::vision
