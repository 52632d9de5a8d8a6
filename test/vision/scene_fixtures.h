#pragma once

#include <cmath>
#include <memory>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/renderer.h"
#include "handeye/vision/scene.h"

namespace handeye::vision::test {

inline double Deg(double degrees) { return degrees * M_PI / 180.0; }

/// A lens like a typical 640 x 480 webcam's: barrel distortion of a few pixels at the corners.
inline CameraModel DistortedCamera() {
  CameraModel camera;
  camera.fx = 610.0;
  camera.fy = 605.0;
  camera.cx = 322.3;
  camera.cy = 236.8;
  camera.distortion << -0.12, 0.05, 0.0008, -0.0005, 0.0;
  return camera;
}

/// T_cam_ref of a camera that sees the point `centre_ref` of ref at `distance_m` straight ahead,
/// with the target rotated by R_cam_ref (identity: facing the camera, upright).
inline Eigen::Isometry3d LookAt(const Eigen::Vector3d& centre_ref, const Eigen::Matrix3d& R_cam_ref,
                                double distance_m, const Eigen::Vector2d& offset_m = {0, 0}) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R_cam_ref;
  T.translation() = Eigen::Vector3d(offset_m.x(), offset_m.y(), distance_m) - R_cam_ref * centre_ref;
  return T;
}

inline Eigen::Matrix3d Tilt(double about_x_rad, double about_y_rad, double in_plane_rad) {
  return (Eigen::AngleAxisd(about_x_rad, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(about_y_rad, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(in_plane_rad, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

inline Eigen::Vector3d BoardCentre(const ChessboardTarget& target) {
  return Eigen::Vector3d(0.5 * (target.inner_cols - 1) * target.square_m,
                         0.5 * (target.inner_rows - 1) * target.square_m, 0.0);
}

inline Scene ChessboardScene(const ChessboardTarget& target, int pixels_per_square = 32) {
  Scene scene;
  scene.quads.push_back(
      target.Quad(std::make_shared<Texture>(MakeChessboardTexture(target, pixels_per_square))));
  return scene;
}

/// The nearest hit of the ray (x, y, 1) of the camera frame with the scene's quads, in the
/// camera frame; false when it hits none. Plain double-precision geometry, independent of the
/// renderer's homographies.
inline bool RayCast(const Scene& scene, const Eigen::Isometry3d& T_cam_ref,
                    const Eigen::Vector3d& ray, Eigen::Vector3d* hit_cam) {
  double best = INFINITY;
  for (const TexturedQuad& quad : scene.quads) {
    const Eigen::Isometry3d T_cam_quad = T_cam_ref * quad.T_ref_quad;
    const Eigen::Vector3d n = T_cam_quad.linear().col(2);
    const double denominator = n.dot(ray);
    if (std::abs(denominator) < 1e-12) continue;
    const double s = n.dot(T_cam_quad.translation()) / denominator;
    if (!(s > 0.0) || s >= best) continue;
    const Eigen::Vector3d p_quad = T_cam_quad.inverse() * (s * ray);
    if (p_quad.x() < 0 || p_quad.x() >= quad.size_x_m || p_quad.y() < 0 ||
        p_quad.y() >= quad.size_y_m) {
      continue;
    }
    best = s;
    *hit_cam = s * ray;
  }
  return std::isfinite(best);
}

}  // namespace handeye::vision::test
