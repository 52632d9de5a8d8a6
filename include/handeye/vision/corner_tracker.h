#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/image.h"

namespace handeye::vision {

/// How CornerTracker follows its points from frame to frame.
struct CornerTrackerOptions {
  /// Side of the Lucas-Kanade window, pixels.
  int window_px = 21;
  /// Pyramid levels above the full image (0: the full image only); each doubles the largest
  /// motion between two frames that the window can follow.
  int pyramid_levels = 3;
  /// Tracking is lost when fewer than this fraction of the starting points survive (and never
  /// with fewer than 4, the least a planar PnP needs).
  double min_points_fraction = 0.5;
  /// Throws std::invalid_argument naming the field.
  void Validate() const;
};

/// The target followed into one more frame: an expected outcome, not an exception.
struct TrackedPose {
  bool tracking = false;  ///< false: lost (or never started); message says why
  std::string message;
  Eigen::Isometry3d T_cam_ref = Eigen::Isometry3d::Identity();  ///< PnP on the tracked points
  double reprojection_rms_px = 0.0;  ///< RMS of |Project(T_cam_ref * object) - tracked pixel|
  /// RMS over the surviving points of their image motion since the previous frame, pixels.
  double motion_rms_px = 0.0;
  /// The surviving points: index into the points given to Start, and pixel now.
  std::vector<int> ids;
  std::vector<Eigen::Vector2d> pixels;
};

/// Follows the corners of a full target detection (chessboard or AprilTag corners, with
/// their target-frame points) from frame to frame with ViSP's pyramidal Lucas-Kanade tracker
/// (vpKltOpencv), and gives T_cam_ref in each frame by the planar PnP of the detectors on the
/// surviving points. Invariant: while tracking, every surviving point keeps its index into
/// the starting points. Tracking is lost (and stays lost until the next Start) when too few
/// points survive, the PnP fails, or its RMS reprojection exceeds the gate: a blank frame or
/// an occlusion then shows as lost rather than as a pose. Not thread-safe; one instance per
/// image stream.
class CornerTracker {
 public:
  /// Throws std::invalid_argument for an invalid camera or options, or a gate that is not a
  /// positive number.
  CornerTracker(const CameraModel& camera, double max_reprojection_rms_px,
                const CornerTrackerOptions& options);
  ~CornerTracker();
  CornerTracker(const CornerTracker&) = delete;
  CornerTracker& operator=(const CornerTracker&) = delete;

  /// Starts (or restarts) tracking on `image` from `pixels`, the image points of
  /// `object_ref` (coplanar, z = 0 in ref), as a detector found them. Throws
  /// std::invalid_argument for an image whose size differs from the camera's, fewer than 4
  /// points, or lists of different lengths.
  void Start(const GrayImage& image, const std::vector<Eigen::Vector3d>& object_ref,
             const std::vector<Eigen::Vector2d>& pixels);
  /// Tracks the points into the next image. Not tracking (message says why) before Start,
  /// after a loss, and for an image of another size than the camera's (which loses tracking).
  TrackedPose Track(const GrayImage& image);
  /// Whether the last Start or Track left the points tracked.
  bool tracking() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace handeye::vision
