#include "handeye/io/lcm_outputs.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <string>

#include <Eigen/Geometry>

#include "handeye/command_t.hpp"
#include "handeye/conditioning_t.hpp"
#include "handeye/estimate_t.hpp"
#include "handeye/status_t.hpp"

namespace handeye::io {
namespace {

template <typename Lcm>
std::vector<uint8_t> Encode(const Lcm& message) {
  std::vector<uint8_t> bytes(static_cast<size_t>(message.getEncodedSize()));
  message.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  return bytes;
}

// estimate_t, conditioning_t and command_t hold nothing of variable length, so a message of
// the type has exactly the encoded size of a default one; anything else is malformed before the generated decoder
// runs (which then checks the fingerprint).
template <typename Lcm>
std::string DecodeFixed(const uint8_t* data, size_t size, const char* type, Lcm* out) {
  const size_t expected = static_cast<size_t>(Lcm().getEncodedSize());
  if (data == nullptr || size != expected) {
    return std::string(type) + ": " + std::to_string(size) + " bytes, expected " +
           std::to_string(expected);
  }
  if (out->decode(data, 0, static_cast<int>(size)) != static_cast<int>(size)) {
    return std::string(type) + ": wrong fingerprint (not a " + type + ")";
  }
  return "";
}

template <typename T>
DecodeResult<T> Malformed(std::string message) {
  DecodeResult<T> r;
  r.status = DecodeStatus::kMalformed;
  r.message = std::move(message);
  return r;
}

template <typename T>
DecodeResult<T> Invalid(std::string message) {
  DecodeResult<T> r;
  r.status = DecodeStatus::kInvalid;
  r.message = std::move(message);
  return r;
}

template <typename T>
DecodeResult<T> Ok(T value) {
  DecodeResult<T> r;
  r.status = DecodeStatus::kOk;
  r.value = std::move(value);
  return r;
}

ObservableCode TranslationCode(core::TranslationObservability t) {
  switch (t) {
    case core::TranslationObservability::kFull: return ObservableCode::kFull;
    case core::TranslationObservability::kLine: return ObservableCode::kLine;
    case core::TranslationObservability::kNone: return ObservableCode::kNone;
  }
  return ObservableCode::kNone;
}

bool ValidCode(int8_t code, int8_t last) { return code >= 0 && code <= last; }

}  // namespace

const char* ToString(EstimateStatus status) {
  switch (status) {
    case EstimateStatus::kInitialising: return "initialising";
    case EstimateStatus::kPartial: return "partial";
    case EstimateStatus::kConverged: return "converged";
    case EstimateStatus::kDegraded: return "degraded";
  }
  return "unknown";
}

const char* ToString(CommandMessage::Command command) {
  switch (command) {
    case CommandMessage::Command::kReset: return "reset";
    case CommandMessage::Command::kSave: return "save";
    case CommandMessage::Command::kPause: return "pause";
    case CommandMessage::Command::kResume: return "resume";
  }
  return "unknown";
}

std::vector<uint8_t> EncodeEstimate(const EstimateMessage& m) {
  handeye::estimate_t e{};
  e.utime = m.utime;
  e.sequence = m.sequence;
  e.status = static_cast<int8_t>(m.status);
  e.setup = m.setup == core::Setup::kEyeInHand ? handeye::estimate_t::SETUP_EYE_IN_HAND
                                               : handeye::estimate_t::SETUP_EYE_TO_HAND;
  e.solver = static_cast<int8_t>(m.solver);
  const Eigen::Vector3d t = m.X.translation();
  Eigen::Quaterniond q(m.X.linear());
  if (q.w() < 0.0) q.coeffs() *= -1.0;
  for (int k = 0; k < 3; ++k) e.translation[k] = t(k);
  e.quaternion[0] = q.w();
  e.quaternion[1] = q.x();
  e.quaternion[2] = q.y();
  e.quaternion[3] = q.z();
  e.scale = m.scale;
  e.scale_stddev = m.scale_stddev;
  e.scale_known = m.scale_known;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) e.covariance[6 * r + c] = m.covariance(r, c);
  }
  e.motions_used = m.motions_used;
  e.stations_used = m.stations_used;
  e.stations_rejected = m.stations_rejected;
  e.residual_rotation_rms_rad = m.residual_rotation_rms_rad;
  e.residual_translation_rms_m = m.residual_translation_rms_m;
  return Encode(e);
}

DecodeResult<EstimateMessage> DecodeEstimate(const uint8_t* data, size_t size) {
  handeye::estimate_t e{};
  if (std::string why = DecodeFixed(data, size, "estimate_t", &e); !why.empty()) {
    return Malformed<EstimateMessage>(why);
  }
  if (!ValidCode(e.status, 3) || !ValidCode(e.setup, 1) || !ValidCode(e.solver, 1)) {
    return Invalid<EstimateMessage>("estimate_t: status, setup or solver code out of range");
  }
  EstimateMessage m;
  m.utime = e.utime;
  m.sequence = e.sequence;
  m.status = static_cast<EstimateStatus>(e.status);
  m.setup = e.setup == handeye::estimate_t::SETUP_EYE_IN_HAND ? core::Setup::kEyeInHand
                                                              : core::Setup::kEyeToHand;
  m.solver = static_cast<EstimateSolver>(e.solver);
  const Eigen::Quaterniond q(e.quaternion[0], e.quaternion[1], e.quaternion[2], e.quaternion[3]);
  if (!(std::abs(q.norm() - 1.0) < 1e-6)) {
    return Invalid<EstimateMessage>("estimate_t: quaternion is not a unit quaternion");
  }
  m.X = Eigen::Isometry3d::Identity();
  m.X.linear() = q.normalized().toRotationMatrix();
  m.X.translation() = Eigen::Vector3d(e.translation[0], e.translation[1], e.translation[2]);
  m.scale = e.scale;
  m.scale_stddev = e.scale_stddev;
  m.scale_known = e.scale_known;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) m.covariance(r, c) = e.covariance[6 * r + c];
  }
  m.motions_used = e.motions_used;
  m.stations_used = e.stations_used;
  m.stations_rejected = e.stations_rejected;
  m.residual_rotation_rms_rad = e.residual_rotation_rms_rad;
  m.residual_translation_rms_m = e.residual_translation_rms_m;
  return Ok(m);
}

std::vector<uint8_t> EncodeConditioning(const ConditioningMessage& m) {
  handeye::conditioning_t c{};
  c.utime = m.utime;
  c.sequence = m.sequence;
  for (int k = 0; k < 9; ++k) c.rotation_eigenvalues[k] = m.rotation_eigenvalues[static_cast<size_t>(k)];
  for (int k = 0; k < 3; ++k) {
    c.translation_eigenvalues[k] = m.translation_eigenvalues[static_cast<size_t>(k)];
    c.free_axis[k] = m.free_axis(k);
    c.rotation_stddev_rad[k] = m.rotation_stddev_rad(k);
    c.translation_stddev_m[k] = m.translation_stddev_m(k);
    c.next_rotation_axis_ee[k] = m.next_rotation_axis_ee(k);
  }
  c.next_rotation_angle_rad = m.next_rotation_angle_rad;
  c.rotation_gap = m.rotation_gap;
  c.rotation_observability = static_cast<int8_t>(m.rotation_observability);
  c.translation_observability = static_cast<int8_t>(m.translation_observability);
  c.scale_observability = static_cast<int8_t>(m.scale_observability);
  return Encode(c);
}

DecodeResult<ConditioningMessage> DecodeConditioning(const uint8_t* data, size_t size) {
  handeye::conditioning_t c{};
  if (std::string why = DecodeFixed(data, size, "conditioning_t", &c); !why.empty()) {
    return Malformed<ConditioningMessage>(why);
  }
  if (!ValidCode(c.rotation_observability, 2) || !ValidCode(c.translation_observability, 2) ||
      !ValidCode(c.scale_observability, 2)) {
    return Invalid<ConditioningMessage>("conditioning_t: observability code out of range");
  }
  ConditioningMessage m;
  m.utime = c.utime;
  m.sequence = c.sequence;
  for (int k = 0; k < 9; ++k) m.rotation_eigenvalues[static_cast<size_t>(k)] = c.rotation_eigenvalues[k];
  for (int k = 0; k < 3; ++k) {
    m.translation_eigenvalues[static_cast<size_t>(k)] = c.translation_eigenvalues[k];
    m.free_axis(k) = c.free_axis[k];
    m.rotation_stddev_rad(k) = c.rotation_stddev_rad[k];
    m.translation_stddev_m(k) = c.translation_stddev_m[k];
    m.next_rotation_axis_ee(k) = c.next_rotation_axis_ee[k];
  }
  m.next_rotation_angle_rad = c.next_rotation_angle_rad;
  m.rotation_gap = c.rotation_gap;
  m.rotation_observability = static_cast<ObservableCode>(c.rotation_observability);
  m.translation_observability = static_cast<ObservableCode>(c.translation_observability);
  m.scale_observability = static_cast<ObservableCode>(c.scale_observability);
  return Ok(m);
}

std::vector<uint8_t> EncodeStatus(const StatusMessage& m) {
  handeye::status_t s{};
  s.utime = m.utime;
  s.frames_received = m.frames_received;
  s.joint_states_received = m.joint_states_received;
  s.frames_dropped = m.frames_dropped;
  s.joint_states_dropped = m.joint_states_dropped;
  s.rejected_decode = m.rejected_decode;
  s.rejected_invalid = m.rejected_invalid;
  s.rejected_no_pose = m.rejected_no_pose;
  s.target_not_found = m.target_not_found;
  s.stations = m.stations;
  s.stations_rejected = m.stations_rejected;
  s.estimate_status = static_cast<int8_t>(m.estimate_status);
  s.note = m.note.substr(0, kMaxStatusNote);
  s.tracker_state = static_cast<int8_t>(m.tracker_state);
  s.paused = m.paused;
  s.last_request_id = m.last_request_id;
  s.image_queue_depth = m.image_queue_depth;
  s.station_queue_depth = m.station_queue_depth;
  s.latency_mean_us = m.latency_mean_us;
  s.latency_max_us = m.latency_max_us;
  s.frames_tracked = m.frames_tracked;
  s.tracking_lost = m.tracking_lost;
  s.target_moving = m.target_moving;
  s.keyframes = m.keyframes;
  s.tracks = m.tracks;
  s.segments = m.segments;
  s.segments_used = m.segments_used;
  const size_t reasons = std::min(m.segment_reasons.size(), kMaxStatusSegmentReasons);
  s.segment_reason.assign(m.segment_reasons.end() - static_cast<long>(reasons), m.segment_reasons.end());
  for (std::string& r : s.segment_reason) r = r.substr(0, kMaxStatusNote);
  s.num_segment_reasons = static_cast<int16_t>(reasons);
  return Encode(s);
}

DecodeResult<StatusMessage> DecodeStatus(const uint8_t* data, size_t size) {
  handeye::status_t s{};
  int decoded = -1;
  if (data != nullptr && size <= static_cast<size_t>(std::numeric_limits<int>::max())) {
    try {  // a negative array length makes the generated decoder throw (std::length_error)
      decoded = s.decode(data, 0, static_cast<int>(size));
    } catch (const std::exception&) {
      decoded = -1;
    }
  }
  if (decoded != static_cast<int>(size)) {
    return Malformed<StatusMessage>("status_t: " + std::to_string(size) +
                                    " bytes that are not one status_t (wrong fingerprint, "
                                    "truncated or trailing bytes)");
  }
  if (!ValidCode(s.tracker_state, 2) || !ValidCode(s.estimate_status, 3)) {
    return Invalid<StatusMessage>("status_t: tracker_state or estimate_status code out of range");
  }
  StatusMessage m;
  m.utime = s.utime;
  m.frames_received = s.frames_received;
  m.joint_states_received = s.joint_states_received;
  m.frames_dropped = s.frames_dropped;
  m.joint_states_dropped = s.joint_states_dropped;
  m.rejected_decode = s.rejected_decode;
  m.rejected_invalid = s.rejected_invalid;
  m.rejected_no_pose = s.rejected_no_pose;
  m.target_not_found = s.target_not_found;
  m.stations = s.stations;
  m.stations_rejected = s.stations_rejected;
  m.estimate_status = static_cast<EstimateStatus>(s.estimate_status);
  m.note = s.note;
  m.tracker_state = static_cast<StatusMessage::Tracker>(s.tracker_state);
  m.paused = s.paused != 0;
  m.last_request_id = s.last_request_id;
  m.image_queue_depth = s.image_queue_depth;
  m.station_queue_depth = s.station_queue_depth;
  m.latency_mean_us = s.latency_mean_us;
  m.latency_max_us = s.latency_max_us;
  m.frames_tracked = s.frames_tracked;
  m.tracking_lost = s.tracking_lost;
  m.target_moving = s.target_moving;
  m.keyframes = s.keyframes;
  m.tracks = s.tracks;
  m.segments = s.segments;
  m.segments_used = s.segments_used;
  m.segment_reasons = s.segment_reason;
  return Ok(m);
}

std::vector<uint8_t> EncodeCommand(const CommandMessage& m) {
  handeye::command_t c{};
  c.utime = m.utime;
  c.request_id = m.request_id;
  c.command = static_cast<int8_t>(m.command);
  return Encode(c);
}

DecodeResult<CommandMessage> DecodeCommand(const uint8_t* data, size_t size) {
  handeye::command_t c{};
  if (std::string why = DecodeFixed(data, size, "command_t", &c); !why.empty()) {
    return Malformed<CommandMessage>(why);
  }
  if (!ValidCode(c.command, 3)) {
    return Invalid<CommandMessage>("command_t: unknown command " + std::to_string(c.command));
  }
  CommandMessage m;
  m.utime = c.utime;
  m.request_id = c.request_id;
  m.command = static_cast<CommandMessage::Command>(c.command);
  return Ok(m);
}

EstimateMessage MakeEstimateMessage(const core::Calibration& calibration, core::Setup setup,
                                    bool known_scale, EstimateStatus status) {
  const core::HandEyeSolution& solution = calibration.solution;
  EstimateMessage m;
  m.status = status;
  m.setup = setup;
  m.solver = calibration.refined ? EstimateSolver::kRefined : EstimateSolver::kLinear;
  m.X = solution.X;
  m.scale_known = known_scale;
  if (!known_scale) {
    m.scale = solution.scales.empty() ? std::numeric_limits<double>::quiet_NaN()
                                      : solution.scales.back();
    // The linear solution has no scale variance: NaN says "not computed".
    m.scale_stddev = solution.scale_stddevs.size() == solution.scales.size() && !solution.scales.empty()
                         ? solution.scale_stddevs.back()
                         : std::numeric_limits<double>::quiet_NaN();
  }
  m.covariance = solution.covariance;
  // A zero variance would read as "known exactly": what is not determined is NaN instead.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const core::Observability& o = solution.observability;
  if (status == EstimateStatus::kInitialising || !o.rotation) {
    m.covariance.topRows<3>().setConstant(nan);
    m.covariance.leftCols<3>().setConstant(nan);
  }
  if (status == EstimateStatus::kInitialising ||
      o.translation == core::TranslationObservability::kNone) {
    m.covariance.bottomRows<3>().setConstant(nan);
    m.covariance.rightCols<3>().setConstant(nan);
  }
  constexpr int64_t kMaxInt32 = std::numeric_limits<int32_t>::max();
  m.motions_used = static_cast<int32_t>(std::min<int64_t>(calibration.pairs_used, kMaxInt32));
  m.stations_used = static_cast<int32_t>(
      std::min<int64_t>(static_cast<int64_t>(calibration.used.size()), kMaxInt32));
  m.stations_rejected = static_cast<int32_t>(
      std::min<int64_t>(static_cast<int64_t>(calibration.rejected.size()), kMaxInt32));
  m.residual_rotation_rms_rad = solution.residuals.rotation_deg_rms * M_PI / 180.0;
  m.residual_translation_rms_m = solution.residuals.translation_m_rms;
  return m;
}

ConditioningMessage MakeConditioningMessage(const core::HandEyeSolution& solution,
                                            bool known_scale) {
  ConditioningMessage m;
  const core::Conditioning& c = solution.conditioning;
  for (int k = 0; k < 9; ++k) m.rotation_eigenvalues[static_cast<size_t>(k)] = c.rotation_eigenvalues(k);
  for (int k = 0; k < 3; ++k) m.translation_eigenvalues[static_cast<size_t>(k)] = c.translation_eigenvalues(k);
  m.rotation_gap = c.rotation_gap;
  const core::Observability& o = solution.observability;
  m.rotation_observability = o.rotation ? ObservableCode::kFull : ObservableCode::kNone;
  m.translation_observability = TranslationCode(o.translation);
  m.scale_observability = known_scale || o.scale ? ObservableCode::kFull : ObservableCode::kNone;
  if (o.translation == core::TranslationObservability::kLine) m.free_axis = o.free_axis;
  const Eigen::Matrix<double, 6, 1> d = solution.covariance.diagonal();
  // std::max keeps a NaN variance (NaN < 0 is false), so an undetermined sigma stays NaN.
  for (int k = 0; k < 3; ++k) {
    m.rotation_stddev_rad(k) = std::sqrt(std::max(d(k), 0.0));
    m.translation_stddev_m(k) = std::sqrt(std::max(d(3 + k), 0.0));
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (!o.rotation) m.rotation_stddev_rad.setConstant(nan);
  if (o.translation == core::TranslationObservability::kNone) {
    m.translation_stddev_m.setConstant(nan);
  }
  return m;
}

}  // namespace handeye::io
