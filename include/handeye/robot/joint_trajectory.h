#pragma once

#include <utility>
#include <vector>

#include <Eigen/Core>

namespace handeye::robot {

/// A joint-space target of a trajectory.
struct JointWaypoint {
  Eigen::VectorXd q;     ///< rad or m, the chain's order
  double move_s = 2.0;   ///< seconds to reach q from the previous waypoint (ignored for the first)
  double dwell_s = 0.0;  ///< seconds at rest at q after reaching it (kQuintic only)
};

enum class TrajectoryProfile {
  /// Rest-to-rest: each move is q_prev + s(tau) (q - q_prev), s = 10 tau^3 - 15 tau^4 + 6 tau^5,
  /// tau = time into the move / move_s: zero velocity and acceleration at every waypoint.
  kQuintic,
  /// One C2 cubic spline through all waypoints at the cumulative move times, zero velocity at
  /// the first and last waypoint (clamped), no stops in between; dwell_s is ignored.
  kContinuous,
};

/// Joint positions and velocities against time for the synthetic world. Time t_s in seconds
/// from the start; the arm is at waypoints[0].q at t = 0, dwells waypoints[0].dwell_s, then
/// moves to each next waypoint in turn.
class JointTrajectory {
 public:
  /// Throws std::invalid_argument naming the waypoint index and field: no waypoints, q empty or
  /// of another size than waypoints[0].q, non-finite q, move_s <= 0 or not finite (from the
  /// second waypoint on), dwell_s < 0 or not finite.
  JointTrajectory(std::vector<JointWaypoint> waypoints, TrajectoryProfile profile);

  double DurationS() const { return leave_.back(); }
  /// Time (s) at which waypoint i is reached (start of its dwell). Precondition (aborts): valid i.
  double ArrivalS(int i) const;
  int WaypointCount() const { return static_cast<int>(waypoints_.size()); }
  TrajectoryProfile Profile() const { return profile_; }

  /// Joints at t_s, clamped to the first / last waypoint outside [0, DurationS()].
  /// Precondition (aborts): t_s finite.
  Eigen::VectorXd Position(double t_s) const;
  /// Joint velocities (rad/s or m/s) at t_s; zero outside [0, DurationS()].
  Eigen::VectorXd Velocity(double t_s) const;

  /// The dwell intervals [start_s, end_s] in which the arm is at rest (kQuintic, dwell_s > 0),
  /// in time order; empty for kContinuous.
  std::vector<std::pair<double, double>> RestIntervals() const;

 private:
  std::vector<JointWaypoint> waypoints_;
  TrajectoryProfile profile_;
  // Waypoint i is reached at arrival_[i] and left at leave_[i] (= arrival_[i] + dwell_s for
  // kQuintic, = arrival_[i] for kContinuous, whose knots are the arrivals). slopes_ holds the
  // spline's velocity at each knot, one column per waypoint (kContinuous).
  std::vector<double> arrival_;
  std::vector<double> leave_;
  Eigen::MatrixXd slopes_;
};

}  // namespace handeye::robot
