#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace handeye::core {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

/// Skew-symmetric matrix [w]x such that [w]x v = w x v.
Eigen::Matrix3d Hat(const Eigen::Vector3d& w);

/// Rotation matrix of the rotation vector w (axis * angle, radians); exact for all angles.
Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w);

/// Rotation vector (axis * angle, angle in [0, pi]) of a rotation matrix. Precondition: R in SO(3).
Eigen::Vector3d LogSO3(const Eigen::Matrix3d& R);

/// Rotation angle of R in radians, in [0, pi]; accurate for small and near-pi angles.
double RotationAngle(const Eigen::Matrix3d& R);

/// Nearest rotation to M in the Frobenius norm (SVD, with the sign of the last singular
/// vector flipped when det(U V^T) < 0). Precondition: M finite.
Eigen::Matrix3d ProjectToSO3(const Eigen::Matrix3d& M);

/// The rotation taking the direction of a to that of b by the smallest angle (Eigen's
/// Quaternion::FromTwoVectors; about an axis orthogonal to both when they are opposite).
/// Precondition: a, b nonzero.
Eigen::Matrix3d RotationBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

/// Right Jacobian of SO(3): ExpSO3(w + dw) ~= ExpSO3(w) ExpSO3(Jr(w) dw).
Eigen::Matrix3d RightJacobianSO3(const Eigen::Vector3d& w);

/// Inverse of RightJacobianSO3: LogSO3(ExpSO3(w) ExpSO3(e)) ~= w + JrInv(w) e.
Eigen::Matrix3d RightJacobianInverseSO3(const Eigen::Vector3d& w);

/// Rigid transform from a rotation vector (radians) and a translation (metres).
Eigen::Isometry3d MakeIsometry(const Eigen::Vector3d& rotation_vector,
                               const Eigen::Vector3d& translation);

/// True when every coefficient of T is finite and its rotation is orthonormal within tol.
bool IsValidRigid(const Eigen::Isometry3d& T, double tol = 1e-6);

}  // namespace handeye::core
