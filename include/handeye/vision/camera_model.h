#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace handeye::vision {

/// Pinhole camera with OpenCV's 5-parameter lens distortion (k1, k2, p1, p2, k3), exactly the
/// model of cv::projectPoints: for p_cam = (X, Y, Z), x = X / Z, y = Y / Z, r^2 = x^2 + y^2,
///   x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
///   y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
///   pixel = (fx x_d + cx, fy y_d + cy).
/// Pixel (x, y) has its centre at image coordinates (x, y), as in OpenCV.
struct CameraModel {
  int width = 640;   ///< pixels
  int height = 480;  ///< pixels
  double fx = 600.0;  ///< pixels
  double fy = 600.0;  ///< pixels
  double cx = 319.5;  ///< pixels
  double cy = 239.5;  ///< pixels
  /// (k1, k2, p1, p2, k3), OpenCV's order.
  Eigen::Matrix<double, 5, 1> distortion = Eigen::Matrix<double, 5, 1>::Zero();

  /// Throws std::invalid_argument naming the field and value: non-positive size or focal
  /// lengths, non-finite values, or a distortion that is not invertible (the distorted radius
  /// not increasing) over the image.
  void Validate() const;
};

/// The 3x3 intrinsic matrix [fx 0 cx; 0 fy cy; 0 0 1].
Eigen::Matrix3d CameraMatrix(const CameraModel& camera);

/// Distorts a point of the unit-z plane (x, y) (normalised, undistorted) into normalised
/// distorted coordinates.
Eigen::Vector2d Distort(const CameraModel& camera, const Eigen::Vector2d& xy);

/// Pixel of a point in the camera frame (metres). Precondition: p_cam.z() > 0 (aborts).
Eigen::Vector2d Project(const CameraModel& camera, const Eigen::Vector3d& p_cam);

/// How well the pixels of `object_points` (target frame) determine the pose T_cam_ref fitted
/// to them: (J^T J)^-1 with J the Jacobian of their projections (distortion included) in the
/// perturbation (R Exp(n), t + n_t), rows and columns [n (rad), n_t (the points' unit)]. Times
/// the pixel noise variance it is the pose's covariance to first order (core::Station's
/// camera_covariance). Zero when the points do not determine the pose (fewer than 3, or J^T J
/// not positive definite) or one lies behind the camera.
Eigen::Matrix<double, 6, 6> PoseCovarianceShape(const CameraModel& camera,
                                                const Eigen::Isometry3d& T_cam_ref,
                                                const std::vector<Eigen::Vector3d>& object_points);

/// The ray (x, y, 1) in the camera frame, on the unit-z plane, that projects to `pixel`:
/// Newton iteration on the distortion (to 1e-12 in normalised coordinates), seeded with the
/// undistorted pixel. Inverse of Project for pixels inside the region where the distortion is
/// invertible (see CameraModel::Validate).
Eigen::Vector3d Unproject(const CameraModel& camera, const Eigen::Vector2d& pixel);

}  // namespace handeye::vision
