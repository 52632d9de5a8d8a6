#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace handeye::robot {

/// One joint-state message as a robot driver reports it (the fields of bot_core
/// joint_state_t), converted at the io edge. Joints are identified by name, never by position:
/// the order in which a driver lists them is its own business.
struct JointState {
  int64_t utime = 0;               ///< microseconds, robot clock
  std::vector<std::string> names;  ///< one per joint
  std::vector<double> positions;   ///< rad (revolute) or m (prismatic), same order as names
  std::vector<double> velocities;  ///< rad/s or m/s; empty when the driver sends none
  std::vector<double> efforts;     ///< N m or N; empty when the driver sends none
};

}  // namespace handeye::robot
