#pragma once

#include <array>
#include <cstdint>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "handeye/robot/joint_state.h"
#include "handeye/robot/kinematics.h"

namespace handeye::robot {

/// Where a query time falls relative to the accepted joint states.
enum class PoseStatus {
  kOk,
  kEmpty,        ///< no joint state accepted yet
  kBeforeFirst,  ///< earlier than the oldest state still held
  kAfterLast,    ///< later than the newest state
  kGap,          ///< the two neighbouring states are more than max_gap_us apart
};
const char* ToString(PoseStatus status);

struct PoseAtResult {
  PoseStatus status = PoseStatus::kEmpty;
  Eigen::Isometry3d T_base_ee = Eigen::Isometry3d::Identity();  ///< valid when kOk
};

struct JointsAtResult {
  PoseStatus status = PoseStatus::kEmpty;
  Eigen::VectorXd q;  ///< chain order, rad or m; valid when kOk
};

/// The recent joint states of one arm, resolved to the chain's joint order, and the arm's pose
/// at any stamp between them. The joints are interpolated linearly between the two accepted
/// states around the stamp, q(t) = q0 + (t - t0) / (t1 - t0) (q1 - q0), then T_base_ee =
/// Forward(q(t)): exact for joints moving at constant velocity, which SLERP of the two poses
/// is not. A bounded ring buffer: when full, the oldest state is dropped. Storage is allocated
/// at construction; Add and the non-allocating JointsAt do not allocate once the resolver has
/// seen the driver's name order. Not thread-safe: one writer, queries from the same thread.
class JointPoseBuffer {
 public:
  struct Options {
    /// Largest interval (microseconds) between two consecutive accepted states across which
    /// the joints are interpolated; a longer one is a gap in the stream.
    int64_t max_gap_us = 20'000;
    /// States held (the oldest is dropped when full).
    int capacity = 2048;
    /// Slack beyond the joint limits (rad or m), see JointResolverOptions::limit_tolerance.
    double limit_tolerance = 1e-6;
    /// A stamp more than this (microseconds) before the newest accepted one is a driver
    /// restart or a clock step, not a late message: the buffer is cleared and the state
    /// accepted (counted in Restarts()). Without it one wild stamp in the future would block
    /// every later message.
    int64_t restart_after_backwards_us = 1'000'000;
    /// Throws std::invalid_argument naming the field (max_gap_us <= 0, capacity < 2,
    /// limit_tolerance < 0 or not finite, restart_after_backwards_us <= 0).
    void Validate() const;
  };

  /// Keeps a copy of the chain. Precondition (aborts): options valid (call Validate on user
  /// input).
  JointPoseBuffer(const SerialChain& chain, const Options& options);

  /// Resolves and stores one state. A rejected state (any JointRejection, including
  /// kTimeInvalid for a utime outside [0, 2^62] and kTimeNotIncreasing when utime <= the
  /// newest accepted utime but within restart_after_backwards_us of it, both checked first)
  /// is counted and leaves the buffer as it was; LastRejectionMessage() says why.
  /// Continuous joints (revolute, no limits) are interpolated the short way round, so a
  /// driver that wraps angles to [-pi, pi] does not swing them through a full turn.
  JointRejection Add(const JointState& state);

  /// Joints at utime (microseconds, robot clock): the exact state at a stored stamp, else
  /// interpolated. q is resized to JointCount() (no allocation when it already has that size).
  PoseStatus JointsAt(int64_t utime, Eigen::VectorXd* q) const;
  JointsAtResult JointsAt(int64_t utime) const;
  /// T_base_ee at utime: Forward of JointsAt.
  PoseAtResult PoseAt(int64_t utime) const;

  int Size() const { return size_; }
  int64_t Accepted() const { return accepted_; }
  /// States dropped from the full buffer to make room.
  int64_t Dropped() const { return dropped_; }
  /// Times the buffer was cleared because the stamps jumped back (driver restart).
  int64_t Restarts() const { return restarts_; }
  /// States rejected for the given reason (kNone counts nothing).
  int64_t Rejected(JointRejection reason) const {
    return rejected_[static_cast<size_t>(reason)];
  }
  const std::string& LastRejectionMessage() const { return last_rejection_.message; }
  /// utime of the oldest and newest state held. Precondition (aborts): Size() > 0.
  int64_t FirstUtime() const;
  int64_t LastUtime() const;
  const SerialChain& Chain() const { return chain_; }

 private:
  int Slot(int logical) const { return (head_ + logical) % options_.capacity; }
  template <typename Vector>
  PoseStatus Interpolate(int64_t utime, Vector* q) const;

  SerialChain chain_;
  Options options_;
  JointResolver resolver_;
  JointResolution scratch_;
  Eigen::Matrix<int64_t, Eigen::Dynamic, 1> utimes_;  // capacity, ring
  Eigen::MatrixXd joints_;                            // JointCount x capacity, ring
  int head_ = 0;                                      // slot of the oldest state
  int size_ = 0;
  int64_t accepted_ = 0;
  int64_t dropped_ = 0;
  int64_t restarts_ = 0;
  std::vector<int> continuous_;  // chain indices of revolute joints without limits
  std::array<int64_t, kJointRejectionCount> rejected_{};
  JointResolution last_rejection_;
};

}  // namespace handeye::robot
