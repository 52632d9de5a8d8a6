#pragma once

#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/image.h"
#include "handeye/vision/scene.h"

namespace handeye::vision {

/// The pose of a calibration target in one image: an expected outcome, not an exception.
struct TargetObservation {
  bool found = false;
  std::string message;  ///< why not found; empty when found
  Eigen::Isometry3d T_cam_target = Eigen::Isometry3d::Identity();  ///< pose of ref in cam
  double reprojection_rms_px = 0.0;  ///< RMS of |Project(T_cam_target * corner) - corner|
  std::vector<Eigen::Vector2d> corners;  ///< pixels, in the order of InnerCorners()
};

/// Chessboard front end: cv::findChessboardCorners (adaptive threshold, normalised, fast
/// check), cornerSubPix, then solvePnP (iterative,
/// with the camera's distortion). Corner order is made unambiguous: a mirrored grid is flipped
/// back (the camera sees the board's front, -z side), and the 180 degree ambiguity is resolved
/// by the colour cue of an asymmetric board (the square beyond corner 0 is black). Throws
/// std::invalid_argument for an invalid target or camera, or an image whose size differs from
/// the camera's.
TargetObservation DetectChessboard(const GrayImage& image, const ChessboardTarget& target,
                                   const CameraModel& camera);

}  // namespace handeye::vision
