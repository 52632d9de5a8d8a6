#include "handeye/core/lie.h"

#include <cmath>

#include <Eigen/SVD>

namespace handeye::core {

Eigen::Matrix3d Hat(const Eigen::Vector3d& w) {
  Eigen::Matrix3d S;
  S << 0.0, -w.z(), w.y(),  //
      w.z(), 0.0, -w.x(),   //
      -w.y(), w.x(), 0.0;
  return S;
}

Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const Eigen::Matrix3d W = Hat(w);
  double a;
  double b;
  if (theta2 < 1e-12) {
    // Taylor series: the closed form loses all digits below ~1e-8 rad.
    a = 1.0 - theta2 / 6.0;
    b = 0.5 - theta2 / 24.0;
  } else {
    const double theta = std::sqrt(theta2);
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  return Eigen::Matrix3d::Identity() + a * W + b * W * W;
}

double RotationAngle(const Eigen::Matrix3d& R) {
  // atan2 of |sin| and cos is accurate over the whole range, unlike acos of the trace.
  const Eigen::Vector3d s(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
  const double sin_theta = 0.5 * s.norm();
  const double cos_theta = 0.5 * (R.trace() - 1.0);
  return std::atan2(sin_theta, cos_theta);
}

Eigen::Vector3d LogSO3(const Eigen::Matrix3d& R) {
  const Eigen::Vector3d s(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
  const double theta = RotationAngle(R);
  if (theta < 1e-6) {
    // theta / sin(theta) = 1 + theta^2 / 6 + O(theta^4).
    return 0.5 * (1.0 + theta * theta / 6.0) * s;
  }
  if (theta < M_PI - 1e-3) {
    return 0.5 * theta / std::sin(theta) * s;
  }
  // Near pi the antisymmetric part vanishes: the symmetric part is
  // cos(theta) I + (1 - cos(theta)) n n^T, which gives the axis; its sign comes from s.
  const Eigen::Matrix3d B = 0.5 * (R + R.transpose());
  const Eigen::Matrix3d S =
      (B - std::cos(theta) * Eigen::Matrix3d::Identity()) / (1.0 - std::cos(theta));
  int k = 0;
  S.diagonal().maxCoeff(&k);
  Eigen::Vector3d n = S.col(k) / std::sqrt(std::max(S(k, k), 1e-300));
  if (n.dot(s) < 0.0) n = -n;
  return theta * n.normalized();
}

Eigen::Matrix3d ProjectToSO3(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  const Eigen::Matrix3d V = svd.matrixV();
  if ((U * V.transpose()).determinant() < 0.0) U.col(2) = -U.col(2);
  return U * V.transpose();
}

// Here rather than at its use in hand_eye_solver.cpp: it instantiates a JacobiSVD of its own,
// which costs that file's compile far more than this one's.
Eigen::Matrix3d RotationBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return Eigen::Quaterniond::FromTwoVectors(a, b).toRotationMatrix();
}

Eigen::Matrix3d RightJacobianSO3(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const Eigen::Matrix3d W = Hat(w);
  if (theta2 < 1e-10) {
    return Eigen::Matrix3d::Identity() - 0.5 * W + W * W / 6.0;
  }
  const double theta = std::sqrt(theta2);
  return Eigen::Matrix3d::Identity() - (1.0 - std::cos(theta)) / theta2 * W +
         (theta - std::sin(theta)) / (theta2 * theta) * W * W;
}

Eigen::Matrix3d RightJacobianInverseSO3(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const Eigen::Matrix3d W = Hat(w);
  if (theta2 < 1e-10) {
    return Eigen::Matrix3d::Identity() + 0.5 * W + W * W / 12.0;
  }
  const double theta = std::sqrt(theta2);
  const double c = 1.0 / theta2 - (1.0 + std::cos(theta)) / (2.0 * theta * std::sin(theta));
  return Eigen::Matrix3d::Identity() + 0.5 * W + c * W * W;
}

Eigen::Isometry3d MakeIsometry(const Eigen::Vector3d& rotation_vector,
                               const Eigen::Vector3d& translation) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = ExpSO3(rotation_vector);
  T.translation() = translation;
  return T;
}

bool IsValidRigid(const Eigen::Isometry3d& T, double tol) {
  if (!T.matrix().allFinite()) return false;
  const Eigen::Matrix3d R = T.linear();
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < tol &&
         R.determinant() > 0.0;
}

}  // namespace handeye::core
