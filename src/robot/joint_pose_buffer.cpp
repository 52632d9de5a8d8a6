#include "handeye/robot/joint_pose_buffer.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "handeye/core/error.h"

namespace handeye::robot {
namespace {

bool OptionsValid(const JointPoseBuffer::Options& options) {
  return options.max_gap_us > 0 && options.capacity >= 2 && options.limit_tolerance >= 0.0 &&
         std::isfinite(options.limit_tolerance);
}

// The options of the buffer's resolver; checks the buffer's options first (the earliest point
// of the constructor).
JointResolverOptions ResolverOptions(const JointPoseBuffer::Options& options) {
  HANDEYE_CHECK(OptionsValid(options), "JointPoseBuffer::Options must be valid (Validate)");
  JointResolverOptions resolver;
  resolver.limit_tolerance = options.limit_tolerance;
  return resolver;
}

}  // namespace

const char* ToString(PoseStatus status) {
  switch (status) {
    case PoseStatus::kOk: return "ok";
    case PoseStatus::kEmpty: return "empty";
    case PoseStatus::kBeforeFirst: return "before first";
    case PoseStatus::kAfterLast: return "after last";
    case PoseStatus::kGap: return "gap";
  }
  return "invalid PoseStatus";
}

void JointPoseBuffer::Options::Validate() const {
  if (max_gap_us <= 0) {
    throw std::invalid_argument("JointPoseBuffer::Options.max_gap_us must be > 0, got " +
                                std::to_string(max_gap_us));
  }
  if (capacity < 2) {
    throw std::invalid_argument("JointPoseBuffer::Options.capacity must be >= 2, got " +
                                std::to_string(capacity));
  }
  if (!(limit_tolerance >= 0.0) || !std::isfinite(limit_tolerance)) {
    throw std::invalid_argument(
        "JointPoseBuffer::Options.limit_tolerance must be finite and >= 0, got " +
        std::to_string(limit_tolerance));
  }
  if (restart_after_backwards_us <= 0) {
    throw std::invalid_argument(
        "JointPoseBuffer::Options.restart_after_backwards_us must be > 0, got " +
        std::to_string(restart_after_backwards_us));
  }
}

JointPoseBuffer::JointPoseBuffer(const SerialChain& chain, const Options& options)
    : chain_(chain),
      options_(options),
      resolver_(chain, ResolverOptions(options)),
      utimes_(options.capacity),
      joints_(chain.JointCount(), options.capacity) {
  scratch_.q.resize(chain.JointCount());
  for (int j = 0; j < chain.JointCount(); ++j) {
    if (chain.JointTypes()[static_cast<size_t>(j)] == JointType::kRevolute &&
        !std::isfinite(chain.LowerLimits()[j]) && !std::isfinite(chain.UpperLimits()[j])) {
      continuous_.push_back(j);
    }
  }
}

JointRejection JointPoseBuffer::Add(const JointState& state) {
  // The stamp first: a stale message is not worth resolving.
  // Stamps within [0, 2^62] keep every difference of two of them far from overflow.
  constexpr int64_t kMaxUtime = int64_t{1} << 62;
  JointRejection rejection = JointRejection::kNone;
  if (state.utime < 0 || state.utime > kMaxUtime) {
    rejection = JointRejection::kTimeInvalid;
    scratch_.rejection = rejection;
    scratch_.message = "utime " + std::to_string(state.utime) + " is not in [0, 2^62] microseconds";
  } else if (size_ > 0 && LastUtime() - state.utime > options_.restart_after_backwards_us) {
    // A restart or clock step: what is held belongs to another timeline.
    head_ = 0;
    size_ = 0;
    ++restarts_;
    rejection = resolver_.Resolve(state, &scratch_);
  } else if (size_ > 0 && state.utime <= LastUtime()) {
    rejection = JointRejection::kTimeNotIncreasing;
    scratch_.rejection = rejection;
    scratch_.message = "utime " + std::to_string(state.utime) +
                       " is not after the last accepted utime " + std::to_string(LastUtime());
  } else {
    rejection = resolver_.Resolve(state, &scratch_);
  }
  if (rejection != JointRejection::kNone) {
    ++rejected_[static_cast<size_t>(rejection)];
    last_rejection_.rejection = rejection;
    last_rejection_.message = scratch_.message;
    return rejection;
  }
  int slot;
  if (size_ == options_.capacity) {
    slot = head_;
    head_ = (head_ + 1) % options_.capacity;
    ++dropped_;
  } else {
    slot = Slot(size_);
    ++size_;
  }
  utimes_[slot] = state.utime;
  joints_.col(slot) = scratch_.q;
  ++accepted_;
  return JointRejection::kNone;
}

int64_t JointPoseBuffer::FirstUtime() const {
  HANDEYE_CHECK(size_ > 0, "FirstUtime of an empty buffer");
  return utimes_[Slot(0)];
}

int64_t JointPoseBuffer::LastUtime() const {
  HANDEYE_CHECK(size_ > 0, "LastUtime of an empty buffer");
  return utimes_[Slot(size_ - 1)];
}

template <typename Vector>
PoseStatus JointPoseBuffer::Interpolate(int64_t utime, Vector* q) const {
  if (size_ == 0) return PoseStatus::kEmpty;
  if (utime < FirstUtime()) return PoseStatus::kBeforeFirst;
  if (utime > LastUtime()) return PoseStatus::kAfterLast;
  // First logical index whose stamp is >= utime; exists since utime <= LastUtime().
  int lo = 0;
  int hi = size_ - 1;
  while (lo < hi) {
    const int mid = lo + (hi - lo) / 2;
    if (utimes_[Slot(mid)] < utime) {
      lo = mid + 1;
    } else {
      hi = mid;
    }
  }
  const int after = Slot(lo);
  if (utimes_[after] == utime) {
    *q = joints_.col(after);
    return PoseStatus::kOk;
  }
  const int before = Slot(lo - 1);  // lo > 0 since utime > FirstUtime()
  const int64_t dt = utimes_[after] - utimes_[before];
  if (dt > options_.max_gap_us) return PoseStatus::kGap;
  const double alpha = static_cast<double>(utime - utimes_[before]) / static_cast<double>(dt);
  *q = (1.0 - alpha) * joints_.col(before) + alpha * joints_.col(after);
  for (const int j : continuous_) {
    const double q0 = joints_(j, before);
    (*q)[j] = q0 + alpha * std::remainder(joints_(j, after) - q0, 2.0 * M_PI);
  }
  return PoseStatus::kOk;
}

PoseStatus JointPoseBuffer::JointsAt(int64_t utime, Eigen::VectorXd* q) const {
  q->resize(chain_.JointCount());
  return Interpolate(utime, q);
}

JointsAtResult JointPoseBuffer::JointsAt(int64_t utime) const {
  JointsAtResult result;
  result.status = JointsAt(utime, &result.q);
  return result;
}

PoseAtResult JointPoseBuffer::PoseAt(int64_t utime) const {
  // Joints on the stack: PoseAt runs at every image stamp.
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, SerialChain::kMaxJoints, 1> q(
      chain_.JointCount());
  PoseAtResult result;
  result.status = Interpolate(utime, &q);
  if (result.status == PoseStatus::kOk) result.T_base_ee = chain_.Forward(q);
  return result;
}

}  // namespace handeye::robot
