#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>

#include "handeye/core/motion.h"
#include "handeye/core/synthetic.h"

namespace handeye::test {

/// The joint covariance of n stations' camera-pose errors that they share, as the poses of one
/// reconstruction share its structure's error: station i's error is G_i c plus its own, c a
/// standard normal 6-vector and G_i a random 6x6 matrix (from *state) whose rows have about
/// the standard deviation rot (rotation, rad) and trans (translation); the own part is
/// independent, `own` times those. Covers the stations of utime 0 .. n-1.
inline core::CameraPoseCovariance SharedCameraCovariance(int n, double rot, double trans, double own, uint64_t* state) {
  Eigen::MatrixXd G(6 * n, 6);
  for (Eigen::Index r = 0; r < G.rows(); ++r) {
    for (Eigen::Index c = 0; c < 6; ++c) G(r, c) = (r % 6 < 3 ? rot : trans) * core::StandardNormal(state) / std::sqrt(6.0);
  }
  core::CameraPoseCovariance joint;
  joint.covariance = G * G.transpose();
  for (Eigen::Index r = 0; r < G.rows(); ++r) joint.covariance(r, r) += std::pow(own * (r % 6 < 3 ? rot : trans), 2);
  for (int i = 0; i < n; ++i) joint.utimes.push_back(i);
  return joint;
}

}  // namespace handeye::test
