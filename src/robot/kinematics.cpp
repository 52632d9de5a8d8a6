#include "handeye/robot/kinematics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <utility>

#include <Eigen/Cholesky>
#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include "handeye/core/error.h"
#include "handeye/core/lie.h"

namespace handeye::robot {
namespace {

// Rotation tolerance of a fixed transform's orthonormality: tighter than any float-rounded
// input would need, loose enough for matrices composed from a few decimal rpy values.
constexpr double kRigidTol = 1e-9;

std::string Num(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.10g", value);
  return buffer;
}

Eigen::Isometry3d Rx(double angle) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return T;
}
Eigen::Isometry3d Rz(double angle) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}
Eigen::Isometry3d Translation(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

// The motion of one joint by q about / along its unit axis.
Eigen::Isometry3d Motion(JointType type, const Eigen::Vector3d& axis, double q) {
  Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
  if (type == JointType::kRevolute) {
    M.linear() = Eigen::AngleAxisd(q, axis).toRotationMatrix();
  } else {
    M.translation() = q * axis;
  }
  return M;
}

std::string JointLabel(size_t index, const std::string& name) {
  return "DhTable.joints[" + std::to_string(index) + "] ('" + name + "')";
}

// Collects what urdfdom reports through console_bridge while parsing, so that a parse failure
// names its cause in the exception instead of only on stderr. console_bridge's handler is
// process-global: the swap is serialised and undone before returning.
class CapturedConsole : public console_bridge::OutputHandler {
 public:
  CapturedConsole() : lock_(Mutex()) { console_bridge::useOutputHandler(this); }
  ~CapturedConsole() override { console_bridge::restorePreviousOutputHandler(); }
  CapturedConsole(const CapturedConsole&) = delete;
  CapturedConsole& operator=(const CapturedConsole&) = delete;

  void log(const std::string& text, console_bridge::LogLevel level, const char*,
           int) override {
    if (level < console_bridge::CONSOLE_BRIDGE_LOG_WARN) return;
    if (!text_.empty()) text_ += "; ";
    text_ += text;
  }
  const std::string& Text() const { return text_; }

 private:
  static std::mutex& Mutex() {
    static std::mutex mutex;
    return mutex;
  }
  std::lock_guard<std::mutex> lock_;
  std::string text_;
};

const char* UrdfTypeName(int type) {
  switch (type) {
    case urdf::Joint::REVOLUTE: return "revolute";
    case urdf::Joint::CONTINUOUS: return "continuous";
    case urdf::Joint::PRISMATIC: return "prismatic";
    case urdf::Joint::FLOATING: return "floating";
    case urdf::Joint::PLANAR: return "planar";
    case urdf::Joint::FIXED: return "fixed";
    default: return "unknown";
  }
}

std::string LinkList(const urdf::ModelInterface& model) {
  std::vector<urdf::LinkSharedPtr> links;
  model.getLinks(links);
  std::string list;
  for (const auto& link : links) {
    if (!list.empty()) list += ", ";
    list += "'" + link->name + "'";
  }
  return list;
}

Eigen::Isometry3d ToIsometry(const urdf::Pose& pose) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(pose.rotation.w, pose.rotation.x, pose.rotation.y,
                                  pose.rotation.z)
                   .normalized()
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(pose.position.x, pose.position.y, pose.position.z);
  return T;
}

}  // namespace

void DhTable::Validate() const {
  std::vector<std::string> problems;
  if (joints.empty()) problems.push_back("DhTable.joints is empty");
  if (static_cast<int>(joints.size()) > SerialChain::kMaxJoints) {
    problems.push_back("DhTable.joints has " + std::to_string(joints.size()) +
                       " joints, more than " + std::to_string(SerialChain::kMaxJoints));
  }
  for (size_t i = 0; i < joints.size(); ++i) {
    const DhJoint& joint = joints[i];
    const std::string label = JointLabel(i, joint.name);
    if (joint.name.empty()) problems.push_back(label + ".name is empty");
    for (size_t j = 0; j < i; ++j) {
      if (!joint.name.empty() && joints[j].name == joint.name) {
        problems.push_back(label + ".name duplicates joints[" + std::to_string(j) + "]");
      }
    }
    const std::pair<const char*, double> fields[] = {
        {"a_m", joint.a_m}, {"alpha_rad", joint.alpha_rad}, {"d_m", joint.d_m},
        {"theta_rad", joint.theta_rad}};
    for (const auto& [field, value] : fields) {
      if (!std::isfinite(value)) {
        problems.push_back(label + "." + field + " is not finite (" + Num(value) + ")");
      }
    }
    if (std::isnan(joint.lower)) problems.push_back(label + ".lower is NaN");
    if (std::isnan(joint.upper)) problems.push_back(label + ".upper is NaN");
    if (joint.lower > joint.upper) {
      problems.push_back(label + ".lower (" + Num(joint.lower) + ") > upper (" +
                         Num(joint.upper) + ")");
    }
  }
  if (!core::IsValidRigid(T_base_link0, kRigidTol)) {
    problems.push_back("DhTable.T_base_link0 is not a finite rigid transform");
  }
  if (!core::IsValidRigid(T_last_flange, kRigidTol)) {
    problems.push_back("DhTable.T_last_flange is not a finite rigid transform");
  }
  if (problems.empty()) return;
  std::string message = "invalid DH table: ";
  for (size_t i = 0; i < problems.size(); ++i) message += (i ? "; " : "") + problems[i];
  throw std::invalid_argument(message);
}

void IkOptions::Validate() const {
  if (max_iterations < 1) {
    throw std::invalid_argument("IkOptions.max_iterations must be >= 1, got " +
                                std::to_string(max_iterations));
  }
  const std::pair<const char*, double> positive[] = {{"tolerance_rad", tolerance_rad},
                                                     {"tolerance_m", tolerance_m},
                                                     {"initial_damping", initial_damping},
                                                     {"min_damping", min_damping},
                                                     {"max_damping", max_damping}};
  for (const auto& [field, value] : positive) {
    if (!(value > 0.0) || !std::isfinite(value)) {
      throw std::invalid_argument(std::string("IkOptions.") + field +
                                  " must be finite and > 0, got " + Num(value));
    }
  }
  if (!(min_damping <= initial_damping && initial_damping <= max_damping)) {
    throw std::invalid_argument("IkOptions: need min_damping <= initial_damping <= max_damping");
  }
}

void SerialChain::AddJoint(const std::string& name, JointType type, const Eigen::Vector3d& axis,
                           double lower, double upper) {
  names_.push_back(name);
  types_.push_back(type);
  axes_.push_back(axis.normalized());
  const Eigen::Index n = static_cast<Eigen::Index>(types_.size());
  lower_.conservativeResize(n);
  upper_.conservativeResize(n);
  lower_[n - 1] = lower;
  upper_[n - 1] = upper;
  fixed_.push_back(Eigen::Isometry3d::Identity());
}

SerialChain SerialChain::FromDh(const DhTable& table) {
  table.Validate();
  SerialChain chain;
  chain.fixed_.push_back(table.T_base_link0);
  for (const DhJoint& joint : table.joints) {
    // Joint motion about z commutes with Rz(theta) Tz(d), so both conventions put the
    // variable part right after Rz(theta) Tz(d) of the fixed transforms.
    const Eigen::Isometry3d Rz_Tz = Rz(joint.theta_rad) * Translation(0, 0, joint.d_m);
    const Eigen::Isometry3d Tx_Rx = Translation(joint.a_m, 0, 0) * Rx(joint.alpha_rad);
    if (table.convention == DhConvention::kModified) {
      chain.fixed_.back() = chain.fixed_.back() * Tx_Rx * Rz_Tz;
      chain.AddJoint(joint.name, joint.type, Eigen::Vector3d::UnitZ(), joint.lower, joint.upper);
    } else {
      chain.AddJoint(joint.name, joint.type, Eigen::Vector3d::UnitZ(), joint.lower, joint.upper);
      chain.fixed_.back() = Rz_Tz * Tx_Rx;
    }
  }
  chain.fixed_.back() = chain.fixed_.back() * table.T_last_flange;
  return chain;
}

SerialChain SerialChain::FromUrdfFile(const std::string& path, const std::string& base_link,
                                      const std::string& tip_link) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw KinematicsError(path + ": cannot open URDF file");
  std::ostringstream text;
  text << file.rdbuf();
  if (file.bad()) throw KinematicsError(path + ": cannot read URDF file");
  return FromUrdfString(text.str(), base_link, tip_link, path);
}

SerialChain SerialChain::FromUrdfString(const std::string& xml, const std::string& base_link,
                                        const std::string& tip_link,
                                        const std::string& source_name) {
  urdf::ModelInterfaceSharedPtr model;
  {
    CapturedConsole console;
    model = urdf::parseURDF(xml);
    if (!model) {
      throw KinematicsError(source_name + ": URDF parse failure" +
                            (console.Text().empty() ? "" : ": " + console.Text()));
    }
  }
  if (!model->getLink(base_link)) {
    throw KinematicsError(source_name + ": unknown base link '" + base_link +
                          "' (links: " + LinkList(*model) + ")");
  }
  urdf::LinkConstSharedPtr link = model->getLink(tip_link);
  if (!link) {
    throw KinematicsError(source_name + ": unknown tip link '" + tip_link +
                          "' (links: " + LinkList(*model) + ")");
  }
  std::vector<urdf::JointConstSharedPtr> path;
  while (link->name != base_link) {
    if (!link->parent_joint) {
      throw KinematicsError(source_name + ": no path from base link '" + base_link +
                            "' to tip link '" + tip_link + "' ('" + base_link +
                            "' is not an ancestor of '" + tip_link + "')");
    }
    path.push_back(link->parent_joint);
    link = link->getParent();
  }
  std::reverse(path.begin(), path.end());

  SerialChain chain;
  chain.fixed_.push_back(Eigen::Isometry3d::Identity());
  for (const auto& joint : path) {
    const std::string where = source_name + ": joint '" + joint->name + "' (" +
                              UrdfTypeName(joint->type) + ") on the path from '" + base_link +
                              "' to '" + tip_link + "'";
    chain.fixed_.back() = chain.fixed_.back() * ToIsometry(joint->parent_to_joint_origin_transform);
    if (joint->type == urdf::Joint::FIXED) continue;
    if (joint->type != urdf::Joint::REVOLUTE && joint->type != urdf::Joint::CONTINUOUS &&
        joint->type != urdf::Joint::PRISMATIC) {
      throw KinematicsError(where + ": only revolute, continuous, prismatic and fixed joints "
                                    "are supported");
    }
    if (joint->mimic) throw KinematicsError(where + ": mimic joints are not supported");
    const Eigen::Vector3d axis(joint->axis.x, joint->axis.y, joint->axis.z);
    if (!axis.allFinite() || axis.norm() == 0.0) {
      throw KinematicsError(where + ": zero or non-finite axis");
    }
    double lower = -std::numeric_limits<double>::infinity();
    double upper = std::numeric_limits<double>::infinity();
    if (joint->type != urdf::Joint::CONTINUOUS && joint->limits) {
      lower = joint->limits->lower;
      upper = joint->limits->upper;
      if (!(lower <= upper)) {
        throw KinematicsError(where + ": limit lower " + Num(lower) + " > upper " + Num(upper));
      }
    }
    if (chain.JointCount() == kMaxJoints) {
      throw KinematicsError(where + ": more than " + std::to_string(kMaxJoints) +
                            " moving joints");
    }
    chain.AddJoint(joint->name,
                   joint->type == urdf::Joint::PRISMATIC ? JointType::kPrismatic
                                                         : JointType::kRevolute,
                   axis, lower, upper);
  }
  if (chain.JointCount() == 0) {
    throw KinematicsError(source_name + ": no moving joint between '" + base_link + "' and '" +
                          tip_link + "'");
  }
  return chain;
}

void SerialChain::SetTool(const Eigen::Isometry3d& T_flange_tool) {
  HANDEYE_CHECK(core::IsValidRigid(T_flange_tool, kRigidTol),
                "tool transform must be a finite rigid transform");
  T_flange_tool_ = T_flange_tool;
}

Eigen::Isometry3d SerialChain::Forward(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  HANDEYE_CHECK(q.size() == JointCount(), "q must have one entry per joint");
  Eigen::Isometry3d T = fixed_[0];
  for (int i = 0; i < JointCount(); ++i) {
    T = T * Motion(types_[i], axes_[i], q[i]) * fixed_[i + 1];
  }
  return T * T_flange_tool_;
}

Eigen::Matrix<double, 6, Eigen::Dynamic> SerialChain::Jacobian(
    const Eigen::Ref<const Eigen::VectorXd>& q) const {
  HANDEYE_CHECK(q.size() == JointCount(), "q must have one entry per joint");
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, JointCount());
  Eigen::Isometry3d T = fixed_[0];
  // First pass: each joint's axis (base frame) into the angular rows and a point on the axis
  // into the linear rows; the motion about / along an axis leaves both unchanged.
  for (int i = 0; i < JointCount(); ++i) {
    J.block<3, 1>(3, i) = T.linear() * axes_[i];
    J.block<3, 1>(0, i) = T.translation();
    T = T * Motion(types_[i], axes_[i], q[i]) * fixed_[i + 1];
  }
  const Eigen::Vector3d p_ee = (T * T_flange_tool_).translation();
  for (int i = 0; i < JointCount(); ++i) {
    const Eigen::Vector3d axis = J.block<3, 1>(3, i);
    if (types_[i] == JointType::kRevolute) {
      J.block<3, 1>(0, i) = axis.cross(p_ee - J.block<3, 1>(0, i));
    } else {
      J.block<3, 1>(0, i) = axis;
      J.block<3, 1>(3, i).setZero();
    }
  }
  return J;
}

IkResult SerialChain::InverseKinematics(const Eigen::Isometry3d& T_base_ee,
                                        const Eigen::VectorXd& q_seed,
                                        const IkOptions& options) const {
  HANDEYE_CHECK(q_seed.size() == JointCount(), "q_seed must have one entry per joint");
  HANDEYE_CHECK(options.max_iterations >= 1 && options.initial_damping > 0.0 &&
                    options.min_damping > 0.0 && options.max_damping > 0.0,
                "IkOptions must be valid (IkOptions::Validate)");
  const auto clamp = [&](Eigen::VectorXd* q) {
    if (options.respect_limits) *q = q->cwiseMax(lower_).cwiseMin(upper_);
  };
  using Vector6d = Eigen::Matrix<double, 6, 1>;
  const auto error = [&](const Eigen::VectorXd& q) {
    const Eigen::Isometry3d T = Forward(q);
    Vector6d e;
    e.head<3>() = T_base_ee.translation() - T.translation();
    e.tail<3>() = core::LogSO3(T_base_ee.linear() * T.linear().transpose());
    return e;
  };

  IkResult result;
  result.q = q_seed;
  clamp(&result.q);
  Vector6d e = error(result.q);
  double cost = e.squaredNorm();
  double damping = options.initial_damping;
  bool stalled = false;
  const auto converged = [&](const Vector6d& err) {
    return err.tail<3>().norm() <= options.tolerance_rad &&
           err.head<3>().norm() <= options.tolerance_m;
  };
  while (!converged(e) && result.iterations < options.max_iterations) {
    ++result.iterations;
    const Eigen::Matrix<double, 6, Eigen::Dynamic> J = Jacobian(result.q);
    bool accepted = false;
    while (!accepted) {
      // Joints at a limit whose step points outward are locked (their columns zeroed) and the
      // step recomputed, so that the free joints compensate instead of the clamp eating the
      // step: without this, convergence crawls when the solution lies at or near a limit.
      Eigen::Matrix<double, 6, Eigen::Dynamic> J_free = J;
      Eigen::VectorXd dq;
      for (int pass = 0; pass <= JointCount(); ++pass) {
        const Eigen::Matrix<double, 6, 6> A =
            J_free * J_free.transpose() + damping * Eigen::Matrix<double, 6, 6>::Identity();
        dq = J_free.transpose() * A.ldlt().solve(e);
        if (!options.respect_limits) break;
        bool locked = false;
        for (int i = 0; i < JointCount(); ++i) {
          const bool outward = (result.q[i] <= lower_[i] && dq[i] < 0.0) ||
                               (result.q[i] >= upper_[i] && dq[i] > 0.0);
          if (outward && !J_free.col(i).isZero(0.0)) {
            J_free.col(i).setZero();
            locked = true;
          }
        }
        if (!locked) break;
      }
      Eigen::VectorXd q_new = result.q + dq;
      clamp(&q_new);
      const Vector6d e_new = error(q_new);
      const double cost_new = e_new.squaredNorm();
      if (q_new.allFinite() && cost_new < cost) {
        result.q = q_new;
        e = e_new;
        cost = cost_new;
        damping = std::max(options.min_damping, damping / 10.0);
        accepted = true;
      } else {
        damping *= 10.0;
        if (damping > options.max_damping) break;
      }
    }
    if (!accepted) {
      stalled = true;
      break;
    }
  }
  result.converged = converged(e);
  const Eigen::Isometry3d T = Forward(result.q);
  result.rotation_error_rad = core::RotationAngle(T_base_ee.linear().transpose() * T.linear());
  result.translation_error_m = (T_base_ee.translation() - T.translation()).norm();
  const std::string errors = "rotation error " + Num(result.rotation_error_rad) +
                             " rad, translation error " + Num(result.translation_error_m) + " m";
  if (result.converged) {
    result.message = "converged in " + std::to_string(result.iterations) + " iterations";
  } else if (stalled) {
    result.message = "stalled after " + std::to_string(result.iterations) +
                     " iterations (no step decreases the error: unreachable pose, joint "
                     "limits or a local minimum), " + errors;
  } else {
    result.message = "did not converge in " + std::to_string(result.iterations) +
                     " iterations, " + errors;
  }
  return result;
}

static_assert(static_cast<int>(JointRejection::kTimeInvalid) + 1 == kJointRejectionCount,
              "kJointRejectionCount counts every JointRejection");

const char* ToString(JointRejection rejection) {
  switch (rejection) {
    case JointRejection::kNone: return "none";
    case JointRejection::kSizeMismatch: return "size mismatch";
    case JointRejection::kMissingJoint: return "missing joint";
    case JointRejection::kDuplicateJoint: return "duplicate joint";
    case JointRejection::kUnknownJoint: return "unknown joint";
    case JointRejection::kNotFinite: return "not finite";
    case JointRejection::kOutOfLimits: return "out of limits";
    case JointRejection::kTimeNotIncreasing: return "time not increasing";
    case JointRejection::kTimeInvalid: return "time invalid";
  }
  return "invalid JointRejection";
}

void JointResolverOptions::Validate() const {
  if (!(limit_tolerance >= 0.0) || !std::isfinite(limit_tolerance)) {
    throw std::invalid_argument("JointResolverOptions.limit_tolerance must be finite and >= 0, "
                                "got " + Num(limit_tolerance));
  }
}

JointResolver::JointResolver(const SerialChain& chain, const JointResolverOptions& options)
    : chain_names_(chain.JointNames()),
      lower_(chain.LowerLimits()),
      upper_(chain.UpperLimits()),
      options_(options) {
  HANDEYE_CHECK(options.limit_tolerance >= 0.0 && std::isfinite(options.limit_tolerance),
                "JointResolverOptions must be valid (JointResolverOptions::Validate)");
  for (size_t i = 0; i < chain_names_.size(); ++i) {
    chain_index_.emplace(chain_names_[i], static_cast<int>(i));
  }
}

void JointResolver::Remap(const std::vector<std::string>& names) {
  cached_names_ = names;
  chain_of_message_.assign(names.size(), -1);
  std::vector<int> message_of_chain(chain_names_.size(), -1);
  std::string duplicates, unknown, missing;
  const auto append = [](std::string* list, const std::string& text) {
    if (!list->empty()) *list += ", ";
    *list += text;
  };
  for (size_t i = 0; i < names.size(); ++i) {
    const auto found = chain_index_.find(names[i]);
    const auto first = std::find(names.begin(), names.begin() + static_cast<long>(i), names[i]);
    if (first != names.begin() + static_cast<long>(i)) {
      append(&duplicates, "'" + names[i] + "' at indices " +
                              std::to_string(first - names.begin()) + " and " +
                              std::to_string(i));
      continue;
    }
    if (found == chain_index_.end()) {
      if (!options_.ignore_unknown_joints) append(&unknown, "'" + names[i] + "'");
      continue;
    }
    chain_of_message_[i] = found->second;
    message_of_chain[found->second] = static_cast<int>(i);
  }
  for (size_t c = 0; c < chain_names_.size(); ++c) {
    if (message_of_chain[c] < 0) append(&missing, "'" + chain_names_[c] + "'");
  }
  // One reason (the first of duplicate, unknown, missing), every problem in the message.
  cached_rejection_ = !duplicates.empty() ? JointRejection::kDuplicateJoint
                      : !unknown.empty()  ? JointRejection::kUnknownJoint
                      : !missing.empty()  ? JointRejection::kMissingJoint
                                          : JointRejection::kNone;
  cached_message_.clear();
  const auto add = [&](const std::string& what, const std::string& list) {
    if (list.empty()) return;
    if (!cached_message_.empty()) cached_message_ += "; ";
    cached_message_ += what + list;
  };
  add("duplicate joint ", duplicates);
  add("unknown joint ", unknown);
  add("missing joint ", missing);
  cache_valid_ = true;
}

JointResolution JointResolver::Resolve(const JointState& state) {
  JointResolution resolution;
  Resolve(state, &resolution);
  return resolution;
}

JointRejection JointResolver::Resolve(const JointState& state, JointResolution* resolution) {
  resolution->message.clear();
  if (state.names.size() != state.positions.size()) {
    resolution->rejection = JointRejection::kSizeMismatch;
    resolution->message = "joint state has " + std::to_string(state.names.size()) +
                          " names but " + std::to_string(state.positions.size()) + " positions";
    return resolution->rejection;
  }
  if (!cache_valid_ || state.names != cached_names_) Remap(state.names);
  if (cached_rejection_ != JointRejection::kNone) {
    resolution->rejection = cached_rejection_;
    resolution->message = cached_message_;
    return resolution->rejection;
  }
  resolution->q.resize(static_cast<Eigen::Index>(chain_names_.size()));
  resolution->rejection = JointRejection::kNone;
  for (size_t i = 0; i < state.names.size(); ++i) {
    const int c = chain_of_message_[i];
    if (c < 0) continue;
    const double value = state.positions[i];
    if (!std::isfinite(value)) {
      resolution->rejection = JointRejection::kNotFinite;
      resolution->message = "joint '" + chain_names_[c] + "' position " + Num(value) +
                            " is not finite";
      return resolution->rejection;
    }
    if (value < lower_[c] - options_.limit_tolerance ||
        value > upper_[c] + options_.limit_tolerance) {
      resolution->rejection = JointRejection::kOutOfLimits;
      resolution->message = "joint '" + chain_names_[c] + "' position " + Num(value) +
                            " outside limits [" + Num(lower_[c]) + ", " + Num(upper_[c]) +
                            "] (tolerance " + Num(options_.limit_tolerance) + ")";
      return resolution->rejection;
    }
    resolution->q[c] = value;
  }
  return resolution->rejection;
}

}  // namespace handeye::robot
