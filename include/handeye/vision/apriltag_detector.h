#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/image.h"
#include "handeye/vision/scene.h"

namespace handeye::vision {

/// The pose of an AprilTagBoard in one image: an expected outcome, not an exception.
struct AprilTagBoardObservation {
  bool found = false;
  std::string message;  ///< why not found; empty when found
  Eigen::Isometry3d T_cam_board = Eigen::Isometry3d::Identity();  ///< pose of the board in cam
  double reprojection_rms_px = 0.0;  ///< RMS over every corner of every tag used
  int tags_used = 0;                 ///< detected tags of the board in the PnP
  /// With one tag the planar pose is ambiguous (IPPE's two solutions); true when the worse
  /// one's RMS reprojection error is below kAprilTagAmbiguityRatio times the better one's.
  /// The caller should not trust such a pose. Always false with two or more tags.
  bool ambiguous = false;
  /// With one tag: the worse IPPE solution's RMS over the better one's (>= 1); 0 otherwise.
  double ambiguity_ratio = 0.0;
  std::vector<int> tag_ids;  ///< the tags used, in board order
  /// Per used tag, its four corners in pixels, in AprilTagTarget::Corners() order.
  std::vector<std::array<Eigen::Vector2d, 4>> corners;
  /// The PnP's correspondences: every corner of every used tag (the tags of `corners`, in
  /// their order) in the board frame, and its pixel.
  std::vector<Eigen::Vector3d> object_points;
  std::vector<Eigen::Vector2d> image_points;
};

/// Below this ratio of the two IPPE solutions' errors a single-tag pose is ambiguous.
constexpr double kAprilTagAmbiguityRatio = 1.5;

/// AprilTag board front end: ViSP's vpDetectorAprilTag (tag36h11, no decimation, edges
/// refined) finds the tags; those of the board (by id; an id seen twice is dropped) give
/// their corners (moved to OpenCV's pixel-centre convention, then cv::cornerSubPix within 0.6
/// of a bit), and one PnP over all of them with the camera's distortion gives
/// T_cam_board: with one tag SOLVEPNP_IPPE (both solutions compared for the ambiguity), with
/// more SOLVEPNP_ITERATIVE; then cv::solvePnPRefineLM. Throws std::invalid_argument for an
/// invalid board or camera, or an image whose size differs from the camera's.
AprilTagBoardObservation DetectAprilTagBoard(const GrayImage& image, const AprilTagBoard& board,
                                             const CameraModel& camera);

}  // namespace handeye::vision
