#include "handeye/robot/joint_trajectory.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/LU>

#include "handeye/core/error.h"

namespace handeye::robot {
namespace {

std::string Where(size_t i) { return "JointTrajectory waypoints[" + std::to_string(i) + "]"; }

// Index of the segment [knots[k], knots[k + 1]] holding t, for t in [knots.front(),
// knots.back()].
size_t Segment(const std::vector<double>& knots, double t) {
  const auto it = std::upper_bound(knots.begin(), knots.end(), t);
  const size_t k = static_cast<size_t>(it - knots.begin());
  return std::min(k == 0 ? 0 : k - 1, knots.size() - 2);
}

}  // namespace

JointTrajectory::JointTrajectory(std::vector<JointWaypoint> waypoints, TrajectoryProfile profile)
    : waypoints_(std::move(waypoints)), profile_(profile) {
  if (waypoints_.empty()) throw std::invalid_argument("JointTrajectory: no waypoints");
  const Eigen::Index dof = waypoints_[0].q.size();
  if (dof == 0) throw std::invalid_argument(Where(0) + ".q is empty");
  for (size_t i = 0; i < waypoints_.size(); ++i) {
    const JointWaypoint& w = waypoints_[i];
    if (w.q.size() != dof) {
      throw std::invalid_argument(Where(i) + ".q has " + std::to_string(w.q.size()) +
                                  " joints, waypoints[0] has " + std::to_string(dof));
    }
    if (!w.q.allFinite()) throw std::invalid_argument(Where(i) + ".q is not finite");
    if (i > 0 && (!(w.move_s > 0.0) || !std::isfinite(w.move_s))) {
      throw std::invalid_argument(Where(i) + ".move_s must be finite and > 0, got " +
                                  std::to_string(w.move_s));
    }
    if (!(w.dwell_s >= 0.0) || !std::isfinite(w.dwell_s)) {
      throw std::invalid_argument(Where(i) + ".dwell_s must be finite and >= 0, got " +
                                  std::to_string(w.dwell_s));
    }
  }
  const bool dwell = profile_ == TrajectoryProfile::kQuintic;
  for (size_t i = 0; i < waypoints_.size(); ++i) {
    arrival_.push_back(i == 0 ? 0.0 : leave_.back() + waypoints_[i].move_s);
    leave_.push_back(arrival_.back() + (dwell ? waypoints_[i].dwell_s : 0.0));
  }
  if (profile_ != TrajectoryProfile::kContinuous) return;

  // Clamped cubic spline in Hermite form: the knot velocities m_k solve, at interior knots,
  // h_k m_{k-1} + 2 (h_{k-1} + h_k) m_k + h_{k-1} m_{k+1} = 3 (h_k D_{k-1} + h_{k-1} D_k)
  // (continuity of the acceleration), h_k = t_{k+1} - t_k, D_k = (q_{k+1} - q_k) / h_k,
  // with m_0 = m_N = 0. The matrix is strictly diagonally dominant, hence regular.
  const int n = static_cast<int>(waypoints_.size());
  slopes_ = Eigen::MatrixXd::Zero(dof, n);
  if (n < 3) return;
  const auto h = [&](int k) { return arrival_[k + 1] - arrival_[k]; };
  const auto D = [&](int k) -> Eigen::VectorXd {
    return (waypoints_[k + 1].q - waypoints_[k].q) / h(k);
  };
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n - 2, n - 2);
  Eigen::MatrixXd b(n - 2, dof);
  for (int k = 1; k <= n - 2; ++k) {
    const int r = k - 1;
    if (r > 0) A(r, r - 1) = h(k);
    A(r, r) = 2.0 * (h(k - 1) + h(k));
    if (r < n - 3) A(r, r + 1) = h(k - 1);
    b.row(r) = (3.0 * (h(k) * D(k - 1) + h(k - 1) * D(k))).transpose();
  }
  slopes_.middleCols(1, n - 2) = A.partialPivLu().solve(b).transpose();
}

double JointTrajectory::ArrivalS(int i) const {
  HANDEYE_CHECK(i >= 0 && i < WaypointCount(), "waypoint index out of range");
  return arrival_[static_cast<size_t>(i)];
}

Eigen::VectorXd JointTrajectory::Position(double t_s) const {
  HANDEYE_CHECK(std::isfinite(t_s), "JointTrajectory::Position needs a finite time");
  const double t = std::clamp(t_s, 0.0, DurationS());
  if (waypoints_.size() == 1) return waypoints_[0].q;
  if (profile_ == TrajectoryProfile::kContinuous) {
    const size_t k = Segment(arrival_, t);
    const double h = arrival_[k + 1] - arrival_[k];
    const double s = (t - arrival_[k]) / h;
    const double s2 = s * s, s3 = s2 * s;
    return (2 * s3 - 3 * s2 + 1) * waypoints_[k].q + (s3 - 2 * s2 + s) * h * slopes_.col(k) +
           (-2 * s3 + 3 * s2) * waypoints_[k + 1].q + (s3 - s2) * h * slopes_.col(k + 1);
  }
  // Waypoint i is held on [arrival_i, leave_i] and approached on [leave_{i-1}, arrival_i].
  for (size_t i = 0; i < waypoints_.size(); ++i) {
    if (t > leave_[i]) continue;
    if (t >= arrival_[i]) return waypoints_[i].q;
    const double tau = (t - leave_[i - 1]) / waypoints_[i].move_s;
    const double s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
    return waypoints_[i - 1].q + s * (waypoints_[i].q - waypoints_[i - 1].q);
  }
  return waypoints_.back().q;
}

Eigen::VectorXd JointTrajectory::Velocity(double t_s) const {
  HANDEYE_CHECK(std::isfinite(t_s), "JointTrajectory::Velocity needs a finite time");
  const Eigen::Index dof = waypoints_[0].q.size();
  if (waypoints_.size() == 1 || t_s < 0.0 || t_s > DurationS()) {
    return Eigen::VectorXd::Zero(dof);
  }
  if (profile_ == TrajectoryProfile::kContinuous) {
    const size_t k = Segment(arrival_, t_s);
    const double h = arrival_[k + 1] - arrival_[k];
    const double s = (t_s - arrival_[k]) / h;
    const double s2 = s * s;
    return ((6 * s2 - 6 * s) * waypoints_[k].q + (-6 * s2 + 6 * s) * waypoints_[k + 1].q) / h +
           (3 * s2 - 4 * s + 1) * slopes_.col(k) + (3 * s2 - 2 * s) * slopes_.col(k + 1);
  }
  for (size_t i = 0; i < waypoints_.size(); ++i) {
    if (t_s > leave_[i]) continue;
    if (t_s >= arrival_[i]) return Eigen::VectorXd::Zero(dof);
    const double move = waypoints_[i].move_s;
    const double tau = (t_s - leave_[i - 1]) / move;
    const double ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau);
    return (ds / move) * (waypoints_[i].q - waypoints_[i - 1].q);
  }
  return Eigen::VectorXd::Zero(dof);
}

std::vector<std::pair<double, double>> JointTrajectory::RestIntervals() const {
  std::vector<std::pair<double, double>> intervals;
  if (profile_ != TrajectoryProfile::kQuintic) return intervals;
  for (size_t i = 0; i < waypoints_.size(); ++i) {
    if (leave_[i] > arrival_[i]) intervals.emplace_back(arrival_[i], leave_[i]);
  }
  return intervals;
}

}  // namespace handeye::robot
