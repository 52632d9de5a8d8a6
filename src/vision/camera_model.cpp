#include "handeye/vision/camera_model.h"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "handeye/core/error.h"

namespace handeye::vision {
namespace {

// Newton's iteration stops when the distorted point is matched to this, in normalised units
// (1e-12 x 600 px focal length = 6e-10 px: well below the 1e-9 px of the tests).
constexpr double kUndistortTolerance = 1e-12;
constexpr int kMaxUndistortIterations = 50;
// Validate() samples the radial profile along the image diagonal this finely.
constexpr int kMonotonicSamples = 200;

// Distortion of (x, y) and its 2x2 Jacobian.
Eigen::Vector2d DistortWithJacobian(const Eigen::Matrix<double, 5, 1>& d, double x, double y,
                                    Eigen::Matrix2d* J) {
  const double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3], k3 = d[4];
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
  const Eigen::Vector2d out(x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y);
  if (J != nullptr) {
    (*J)(0, 0) = radial + 2.0 * x * x * dradial_dr2 + 2.0 * p1 * y + 6.0 * p2 * x;
    (*J)(0, 1) = 2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y;
    (*J)(1, 0) = 2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y;
    (*J)(1, 1) = radial + 2.0 * y * y * dradial_dr2 + 6.0 * p1 * y + 2.0 * p2 * x;
  }
  return out;
}

void Require(bool ok, std::vector<std::string>* problems, const std::string& what) {
  if (!ok) problems->push_back(what);
}

std::string Str(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

}  // namespace

void CameraModel::Validate() const {
  std::vector<std::string> problems;
  Require(width > 0, &problems, "width " + std::to_string(width) + " must be positive");
  Require(height > 0, &problems, "height " + std::to_string(height) + " must be positive");
  Require(std::isfinite(fx) && fx > 0, &problems, "fx " + Str(fx) + " must be positive");
  Require(std::isfinite(fy) && fy > 0, &problems, "fy " + Str(fy) + " must be positive");
  Require(std::isfinite(cx), &problems, "cx " + Str(cx) + " must be finite");
  Require(std::isfinite(cy), &problems, "cy " + Str(cy) + " must be finite");
  Require(distortion.allFinite(), &problems, "distortion must be finite");
  if (problems.empty()) {
    // The radial factor r (1 + k1 r^2 + k2 r^4 + k3 r^6) must increase out to the farthest
    // image corner (with margin), or pixels have several rays and Unproject is ambiguous.
    const double corner_x = std::max(cx, width - 1 - cx) / fx;
    const double corner_y = std::max(cy, height - 1 - cy) / fy;
    const double r_max = 1.5 * std::hypot(corner_x, corner_y);
    double previous = 0.0;
    for (int k = 1; k <= kMonotonicSamples; ++k) {
      const double r = r_max * k / kMonotonicSamples;
      const double r2 = r * r;
      const double rd = r * (1.0 + r2 * (distortion[0] + r2 * (distortion[1] + r2 * distortion[4])));
      if (!(rd > previous)) {
        problems.push_back("distortion (k1, k2, k3) = (" + Str(distortion[0]) + ", " +
                           Str(distortion[1]) + ", " + Str(distortion[4]) +
                           ") folds over at normalised radius " + Str(r) +
                           ": not invertible over the image");
        break;
      }
      previous = rd;
    }
  }
  if (!problems.empty()) {
    std::string message = "CameraModel:";
    for (const std::string& p : problems) message += " " + p + ";";
    throw std::invalid_argument(message);
  }
}

Eigen::Matrix3d CameraMatrix(const CameraModel& camera) {
  Eigen::Matrix3d K;
  K << camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0;
  return K;
}

Eigen::Vector2d Distort(const CameraModel& camera, const Eigen::Vector2d& xy) {
  return DistortWithJacobian(camera.distortion, xy.x(), xy.y(), nullptr);
}

Eigen::Vector2d Project(const CameraModel& camera, const Eigen::Vector3d& p_cam) {
  HANDEYE_CHECK(p_cam.z() > 0.0, "Project: point not in front of the camera");
  const Eigen::Vector2d d = Distort(camera, p_cam.head<2>() / p_cam.z());
  return Eigen::Vector2d(camera.fx * d.x() + camera.cx, camera.fy * d.y() + camera.cy);
}

Eigen::Matrix<double, 6, 6> PoseCovarianceShape(const CameraModel& camera,
                                                const Eigen::Isometry3d& T_cam_ref,
                                                const std::vector<Eigen::Vector3d>& object_points) {
  using Matrix6d = Eigen::Matrix<double, 6, 6>;
  if (object_points.size() < 3) return Matrix6d::Zero();
  const Eigen::Matrix3d R = T_cam_ref.linear();
  Matrix6d information = Matrix6d::Zero();
  for (const Eigen::Vector3d& p : object_points) {
    const Eigen::Vector3d p_cam = T_cam_ref * p;
    if (!(p_cam.z() > 0.0)) return Matrix6d::Zero();
    // d pixel / d p_cam by central differences (the distortion's closed-form Jacobian is
    // not worth its length here), then the chain through the pose perturbation:
    // d p_cam / d n = -R [p]x, d p_cam / d n_t = I.
    Eigen::Matrix<double, 2, 3> d_pixel;
    const double h = 1e-6 * p_cam.z();
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d step = Eigen::Vector3d::Zero();
      step(k) = h;
      d_pixel.col(k) = (Project(camera, p_cam + step) - Project(camera, p_cam - step)) / (2.0 * h);
    }
    Eigen::Matrix3d p_hat;
    p_hat << 0.0, -p.z(), p.y(), p.z(), 0.0, -p.x(), -p.y(), p.x(), 0.0;
    Eigen::Matrix<double, 2, 6> J;
    J.leftCols<3>() = -d_pixel * R * p_hat;
    J.rightCols<3>() = d_pixel;
    information.noalias() += J.transpose() * J;
  }
  const Eigen::LDLT<Matrix6d> ldlt(information);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-12 * ldlt.vectorD().maxCoeff())) {
    return Matrix6d::Zero();
  }
  Matrix6d shape = ldlt.solve(Matrix6d::Identity());
  shape = 0.5 * (shape + shape.transpose()).eval();
  return shape.allFinite() ? shape : Matrix6d::Zero();
}

Eigen::Vector3d Unproject(const CameraModel& camera, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d target((pixel.x() - camera.cx) / camera.fx,
                               (pixel.y() - camera.cy) / camera.fy);
  Eigen::Vector2d xy = target;
  for (int k = 0; k < kMaxUndistortIterations; ++k) {
    Eigen::Matrix2d J;
    const Eigen::Vector2d residual =
        DistortWithJacobian(camera.distortion, xy.x(), xy.y(), &J) - target;
    if (residual.norm() < kUndistortTolerance) break;
    xy -= J.inverse() * residual;
  }
  return Eigen::Vector3d(xy.x(), xy.y(), 1.0);
}

}  // namespace handeye::vision
