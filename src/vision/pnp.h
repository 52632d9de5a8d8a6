#pragma once

// Shared by the target detectors (private to src/vision): input checks and the PnP of a
// planar target with the camera's distortion.

#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/image.h"

namespace handeye::vision::detail {

/// Validates the camera and throws std::invalid_argument, prefixed by `who`, for an image
/// whose size or pixel count differs from the camera's.
void CheckDetectorInput(const char* who, const GrayImage& image, const CameraModel& camera);

/// The camera matrix and the distortion vector [k1, k2, p1, p2, k3] for OpenCV.
void CameraMats(const CameraModel& camera, cv::Mat* K, cv::Mat* dist);

/// The pose of a Rodrigues vector and a translation (OpenCV's rvec, tvec).
Eigen::Isometry3d ToIsometry(const cv::Mat& rvec, const cv::Mat& tvec);

/// RMS of |Project(T_cam_ref * object[k]) - pixels[k]| over k; false (and `message`) when a
/// point lands behind the camera.
bool ReprojectionRms(const CameraModel& camera, const Eigen::Isometry3d& T_cam_ref,
                     const std::vector<Eigen::Vector3d>& object,
                     const std::vector<Eigen::Vector2d>& pixels, double* rms_px,
                     std::string* message);

struct PnpResult {
  bool ok = false;
  std::string message;  ///< why not ok
  Eigen::Isometry3d T_cam_ref = Eigen::Isometry3d::Identity();
  double rms_px = 0.0;
  /// With 4 points: the RMS of IPPE's other solution over the kept one's, before the
  /// refinement; else 0.
  double ambiguity_ratio = 0.0;
};

/// Pose of coplanar points (z = 0 in ref) from their pixels: with 4 points SOLVEPNP_IPPE
/// (both solutions compared, the better kept), with more SOLVEPNP_ITERATIVE; then
/// cv::solvePnPRefineLM, all with the camera's distortion.
PnpResult SolvePlanarPnp(const std::vector<Eigen::Vector3d>& object,
                         const std::vector<Eigen::Vector2d>& pixels, const CameraModel& camera);

}  // namespace handeye::vision::detail
