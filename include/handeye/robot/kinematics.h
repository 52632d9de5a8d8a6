#pragma once

#include <limits>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "handeye/core/error.h"
#include "handeye/robot/joint_state.h"

namespace handeye::robot {

/// Denavit-Hartenberg parameter conventions.
enum class DhConvention {
  /// Classic (distal) DH: T_{i-1,i} = Rz(theta_i + q_i) Tz(d_i) Tx(a_i) Rx(alpha_i); joint i
  /// moves about the z axis of frame i-1 (e.g. Universal Robots).
  kStandard,
  /// Craig's modified (proximal) DH: T_{i-1,i} = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i + q_i)
  /// Tz(d_i), the a and alpha of row i being those before joint i (e.g. Franka Emika).
  kModified,
};

enum class JointType { kRevolute, kPrismatic };

/// One row of a DH table; lengths in metres, angles in radians.
struct DhJoint {
  std::string name;
  JointType type = JointType::kRevolute;
  double a_m = 0.0;
  double alpha_rad = 0.0;
  /// Revolute: constant offset along z. Prismatic: the offset to which q is added.
  double d_m = 0.0;
  /// Revolute: the offset to which q is added. Prismatic: constant rotation about z.
  double theta_rad = 0.0;
  /// Joint limits on q (rad or m); infinite means unlimited.
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
};

/// A serial arm as a DH table between two fixed transforms.
struct DhTable {
  DhConvention convention = DhConvention::kStandard;
  std::vector<DhJoint> joints;
  /// Fixed transform from the robot base to the frame in which the first row is expressed.
  Eigen::Isometry3d T_base_link0 = Eigen::Isometry3d::Identity();
  /// Fixed transform after the last row (e.g. the Panda flange, Tz(0.107 m)).
  Eigen::Isometry3d T_last_flange = Eigen::Isometry3d::Identity();
  /// Throws std::invalid_argument naming the joint index and name and the field: no joints,
  /// empty or duplicate names, non-finite parameters, NaN limits or lower > upper, fixed
  /// transforms that are not finite rigid transforms.
  void Validate() const;
};

/// A problem with a kinematic description (URDF file or string): the message names the source
/// and what is wrong; kind() is ErrorKind::kKinematics.
class KinematicsError : public Error {
 public:
  explicit KinematicsError(const std::string& message) : Error(ErrorKind::kKinematics, message) {}
};

struct IkOptions {
  int max_iterations = 200;
  /// Converged when the rotation error (rad) and the translation error (m) of the pose are both
  /// at or below these.
  double tolerance_rad = 1e-10;
  double tolerance_m = 1e-10;
  /// Keep every iterate inside [lower, upper] (by clamping); otherwise limits are ignored.
  bool respect_limits = true;
  /// Levenberg-Marquardt damping of J J^T (m^2 and rad^2 mixed, as the error vector is) at
  /// the first iteration; multiplied by 10 after a rejected step, divided by 10 after an
  /// accepted one, never below min_damping.
  double initial_damping = 1e-3;
  double min_damping = 1e-14;
  /// Gives up (stalled) when the damping must exceed this for a step to decrease the error.
  double max_damping = 1e8;
  /// Throws std::invalid_argument naming the field.
  void Validate() const;
};

/// Outcome of InverseKinematics: an expected numerical result, never an exception.
struct IkResult {
  bool converged = false;
  Eigen::VectorXd q;                  ///< best joints found (rad or m), the chain's order
  double rotation_error_rad = 0.0;    ///< angle of R_target^T R(q)
  double translation_error_m = 0.0;   ///< |t_target - t(q)|
  int iterations = 0;
  std::string message;                ///< why it stopped
};

/// An open serial chain: T_base_ee(q) = F_0 M_1(q_1) F_1 ... M_n(q_n) F_n T_flange_tool,
/// where F_i are fixed transforms and M_i(q) a rotation by q about (revolute), or translation
/// by q along (prismatic), the unit axis a_i of joint frame i. DH tables and URDF chains are
/// both brought to this form, which is what Forward, Jacobian and InverseKinematics work on.
/// Invariant: fixed_.size() == JointCount() + 1, every axis unit length.
class SerialChain {
 public:
  /// Largest number of moving joints of a chain (real arms have 6-7); lets the hot paths keep
  /// joint vectors on the stack.
  static constexpr int kMaxJoints = 32;

  /// Throws std::invalid_argument (DhTable::Validate, or more than kMaxJoints joints).
  static SerialChain FromDh(const DhTable& table);
  /// The chain of a URDF from base_link to tip_link: fixed joints folded into the neighbouring
  /// fixed transforms, revolute / continuous / prismatic joints kept (limits from <limit>,
  /// continuous = unlimited), floating and planar joints refused. Throws KinematicsError naming
  /// the file and what is wrong (unreadable file, parse failure, unknown link, no path from
  /// base to tip, unsupported joint type, mimic joint, zero axis).
  static SerialChain FromUrdfFile(const std::string& path, const std::string& base_link,
                                  const std::string& tip_link);
  /// As FromUrdfFile with the XML text; source_name names it in error messages.
  static SerialChain FromUrdfString(const std::string& xml, const std::string& base_link,
                                    const std::string& tip_link, const std::string& source_name);

  /// Optional fixed flange-to-tool transform; Forward, Jacobian and InverseKinematics then work
  /// on the tool frame. Precondition (aborts): a finite rigid transform.
  void SetTool(const Eigen::Isometry3d& T_flange_tool);
  const Eigen::Isometry3d& Tool() const { return T_flange_tool_; }

  int JointCount() const { return static_cast<int>(types_.size()); }
  const std::vector<std::string>& JointNames() const { return names_; }
  const std::vector<JointType>& JointTypes() const { return types_; }
  Eigen::VectorXd LowerLimits() const { return lower_; }
  Eigen::VectorXd UpperLimits() const { return upper_; }

  /// T_base_ee at joints q (rad or m, the chain's order); ee is the tool when one is set.
  /// Precondition (aborts): q.size() == JointCount().
  Eigen::Isometry3d Forward(const Eigen::Ref<const Eigen::VectorXd>& q) const;

  /// Geometric Jacobian in the base frame: rows 0-2 the linear velocity of the ee origin (m/s),
  /// rows 3-5 the angular velocity (rad/s), both expressed in base, per unit joint velocity.
  /// Precondition (aborts): q.size() == JointCount().
  Eigen::Matrix<double, 6, Eigen::Dynamic> Jacobian(
      const Eigen::Ref<const Eigen::VectorXd>& q) const;

  /// Joints q with Forward(q) = T_base_ee, from q_seed, by damped least squares (Levenberg-
  /// Marquardt) on e = [t_target - t(q); Log(R_target R(q)^T)] with the Jacobian above.
  /// Redundant chains get the minimum-norm step. Preconditions (abort): q_seed.size() ==
  /// JointCount(), options valid (call options.Validate() on user input). Unreachable poses
  /// return converged = false with the best q and its errors.
  IkResult InverseKinematics(const Eigen::Isometry3d& T_base_ee, const Eigen::VectorXd& q_seed,
                             const IkOptions& options = {}) const;

 private:
  SerialChain() = default;
  void AddJoint(const std::string& name, JointType type, const Eigen::Vector3d& axis,
                double lower, double upper);

  std::vector<Eigen::Isometry3d> fixed_;  // F_0 .. F_n
  std::vector<Eigen::Vector3d> axes_;     // a_1 .. a_n, unit, in joint frame i
  std::vector<JointType> types_;
  std::vector<std::string> names_;
  Eigen::VectorXd lower_;
  Eigen::VectorXd upper_;
  Eigen::Isometry3d T_flange_tool_ = Eigen::Isometry3d::Identity();
};

/// Why a joint-state message was not turned into joints.
enum class JointRejection {
  kNone,
  kSizeMismatch,       ///< names and positions differ in length
  kMissingJoint,       ///< a chain joint absent from the message
  kDuplicateJoint,     ///< a name listed twice
  kUnknownJoint,       ///< a name the chain does not have
  kNotFinite,          ///< NaN or infinite position
  kOutOfLimits,        ///< position beyond the joint limits plus the tolerance
  kTimeNotIncreasing,  ///< utime at or before the last accepted one (JointPoseBuffer)
  kTimeInvalid,        ///< utime not in [0, 2^62] microseconds (JointPoseBuffer)
};
constexpr int kJointRejectionCount = 9;
const char* ToString(JointRejection rejection);

/// A message resolved to the chain's joint order.
struct JointResolution {
  JointRejection rejection = JointRejection::kNone;
  std::string message;  ///< empty when accepted; else names the joint and the value
  Eigen::VectorXd q;    ///< chain order (rad or m); valid only when rejection == kNone
};

struct JointResolverOptions {
  /// Slack beyond the joint limits (rad or m): drivers send positions as float (bot_core
  /// joint_state_t), which rounds a position at a limit by up to ~2e-7.
  double limit_tolerance = 1e-6;
  /// Accept messages that also carry joints the chain does not have (e.g. gripper fingers);
  /// otherwise they are rejected as kUnknownJoint.
  bool ignore_unknown_joints = false;
  /// Throws std::invalid_argument naming the field.
  void Validate() const;
};

/// Maps joint-state messages, whose joints are identified by name in any order, to the chain's
/// order, and checks them. The name-to-index mapping of the last name order seen is cached: a
/// message listing the same names in the same order as the previous one costs one string
/// comparison per joint and no allocation (the daemon runs this at 250-1000 Hz).
class JointResolver {
 public:
  /// Keeps a copy of the chain's names and limits. Precondition (aborts): options valid.
  explicit JointResolver(const SerialChain& chain, const JointResolverOptions& options = {});

  JointResolution Resolve(const JointState& state);
  /// As above into *resolution, reusing its storage (no allocation once q has the chain's size
  /// and the message is accepted). Returns resolution->rejection.
  JointRejection Resolve(const JointState& state, JointResolution* resolution);

 private:
  void Remap(const std::vector<std::string>& names);

  std::vector<std::string> chain_names_;
  Eigen::VectorXd lower_;
  Eigen::VectorXd upper_;
  JointResolverOptions options_;
  std::unordered_map<std::string, int> chain_index_;  // built once
  // Cache of the last name order seen.
  std::vector<std::string> cached_names_;
  std::vector<int> chain_of_message_;  // message index -> chain index, -1 unknown
  JointRejection cached_rejection_ = JointRejection::kNone;
  std::string cached_message_;
  bool cache_valid_ = false;
};

}  // namespace handeye::robot
