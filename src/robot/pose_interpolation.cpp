#include "handeye/robot/pose_interpolation.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "handeye/core/error.h"
#include "handeye/core/lie.h"

namespace handeye::robot {

Eigen::Isometry3d InterpolatePose(const Eigen::Isometry3d& T0, const Eigen::Isometry3d& T1,
                                  double alpha) {
  // The relative rotation's log has angle in [0, pi]: that is the shortest path, and it does
  // not depend on quaternion signs because it works on the matrices.
  const Eigen::Matrix3d R0 = T0.linear();
  const Eigen::Vector3d w_0_1 = core::LogSO3(R0.transpose() * T1.linear());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R0 * core::ExpSO3(alpha * w_0_1);
  T.translation() = (1.0 - alpha) * T0.translation() + alpha * T1.translation();
  return T;
}

void AssociationOptions::Validate() const {
  if (max_dt_us < 0) {
    throw std::invalid_argument("AssociationOptions.max_dt_us must be >= 0, got " +
                                std::to_string(max_dt_us));
  }
}

AssociationResult AssociateByTime(const std::vector<RobotSample>& robot,
                                  const std::vector<CameraSample>& camera,
                                  const AssociationOptions& options) {
  const auto by_time = [](const RobotSample& a, const RobotSample& b) {
    return a.utime < b.utime;
  };
  HANDEYE_CHECK(std::is_sorted(robot.begin(), robot.end(), by_time),
                "robot samples must be sorted by utime");

  AssociationResult result;
  result.stations.reserve(camera.size());
  for (const CameraSample& sample : camera) {
    const int64_t utime = sample.utime + options.time_offset_us;
    // First robot sample at or after the stamp.
    const auto after = std::lower_bound(
        robot.begin(), robot.end(), utime,
        [](const RobotSample& r, int64_t t) { return r.utime < t; });
    core::Station station;
    station.utime = utime;
    station.T_cam_ref = sample.T_cam_ref;
    if (after != robot.end() && after->utime == utime) {
      station.T_base_ee = after->T_base_ee;
      result.stations.push_back(station);
      continue;
    }
    if (after == robot.begin()) {
      ++result.dropped_before_first;
      continue;
    }
    if (after == robot.end()) {
      ++result.dropped_after_last;
      continue;
    }
    const auto before = std::prev(after);
    if (utime - before->utime > options.max_dt_us || after->utime - utime > options.max_dt_us) {
      ++result.dropped_gap;
      continue;
    }
    const double alpha = static_cast<double>(utime - before->utime) /
                         static_cast<double>(after->utime - before->utime);
    station.T_base_ee = InterpolatePose(before->T_base_ee, after->T_base_ee, alpha);
    result.stations.push_back(station);
  }
  return result;
}

}  // namespace handeye::robot
