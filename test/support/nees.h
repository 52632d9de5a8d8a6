#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include "handeye/core/lie.h"

namespace handeye::test {

/// Normalised estimation error squared of the estimate X against the truth: d^T cov^-1 d with
/// d the right perturbation X Exp(d) = truth ([omega; v] in X's camera frame, rotation first),
/// the convention of the published covariance. Chi-square(6) when the covariance is honest.
inline double Nees(const Eigen::Isometry3d& X, const Eigen::Isometry3d& truth,
                   const Eigen::Matrix<double, 6, 6>& cov) {
  Eigen::Matrix<double, 6, 1> d;
  d.head<3>() = core::LogSO3(X.linear().transpose() * truth.linear());
  d.tail<3>() = X.linear().transpose() * (truth.translation() - X.translation());
  return d.dot(cov.ldlt().solve(d));
}

}  // namespace handeye::test
