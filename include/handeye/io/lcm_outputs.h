#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/calibration.h"
#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/lie.h"
#include "handeye/core/motion.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/lcm_messages.h"

namespace handeye::io {

/// The daemon's judgement of its estimate (estimate_t.status).
enum class EstimateStatus : int8_t {
  kInitialising = 0,  ///< nothing determined yet
  kPartial = 1,       ///< some of X determined (conditioning says what)
  kConverged = 2,     ///< X determined and its predicted sigmas within the bounds
  kDegraded = 3,      ///< was determined; the newest stations disagree with it
};
const char* ToString(EstimateStatus status);

/// Which solver produced the published X (estimate_t.solver).
enum class EstimateSolver : int8_t { kLinear = 0, kRefined = 1 };

/// Observability codes of conditioning_t.
enum class ObservableCode : int8_t { kFull = 0, kLine = 1, kNone = 2 };

/// handeye.estimate_t as a plain struct: X is T_ee_cam (eye-in-hand) or T_base_cam
/// (eye-to-hand), metres; covariance of X Exp(d), d = [omega (rad); v (m)], rotation first.
struct EstimateMessage {
  int64_t utime = 0;
  int64_t sequence = 0;
  EstimateStatus status = EstimateStatus::kInitialising;
  core::Setup setup = core::Setup::kEyeInHand;
  EstimateSolver solver = EstimateSolver::kLinear;
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  double scale = 1.0;
  double scale_stddev = 0.0;
  bool scale_known = true;
  core::Matrix6d covariance = core::Matrix6d::Zero();
  int32_t motions_used = 0;
  int32_t stations_used = 0;
  int32_t stations_rejected = 0;
  double residual_rotation_rms_rad = 0.0;
  double residual_translation_rms_m = 0.0;
};

/// handeye.conditioning_t as a plain struct (see lcmtypes/handeye_conditioning_t.lcm).
struct ConditioningMessage {
  int64_t utime = 0;
  int64_t sequence = 0;
  std::array<double, 9> rotation_eigenvalues{};
  std::array<double, 3> translation_eigenvalues{};
  double rotation_gap = 0.0;
  ObservableCode rotation_observability = ObservableCode::kNone;
  ObservableCode translation_observability = ObservableCode::kNone;
  ObservableCode scale_observability = ObservableCode::kFull;
  Eigen::Vector3d free_axis = Eigen::Vector3d::Zero();
  Eigen::Vector3d rotation_stddev_rad = Eigen::Vector3d::Zero();
  Eigen::Vector3d translation_stddev_m = Eigen::Vector3d::Zero();
  /// Unit axis in the end-effector frame of the advised next rotation; zero for none.
  Eigen::Vector3d next_rotation_axis_ee = Eigen::Vector3d::Zero();
  double next_rotation_angle_rad = 0.0;  ///< of the advised rotation; zero for none
};

/// The longest status_t.note EncodeStatus sends.
constexpr size_t kMaxStatusNote = 512;

/// handeye.status_t as a plain struct (see lcmtypes/handeye_status_t.lcm).
struct StatusMessage {
  enum class Tracker : int8_t { kIdle = 0, kTracking = 1, kLost = 2 };
  int64_t utime = 0;
  int64_t frames_received = 0;
  int64_t joint_states_received = 0;
  int64_t frames_dropped = 0;
  int64_t joint_states_dropped = 0;
  int64_t rejected_decode = 0;
  int64_t rejected_invalid = 0;
  int64_t rejected_no_pose = 0;
  int64_t target_not_found = 0;
  int32_t stations = 0;
  int32_t stations_rejected = 0;
  EstimateStatus estimate_status = EstimateStatus::kInitialising;
  std::string note;  ///< at most kMaxStatusNote bytes on the wire (longer is cut)
  Tracker tracker_state = Tracker::kIdle;
  bool paused = false;
  int64_t last_request_id = -1;
  int32_t image_queue_depth = 0;
  int32_t station_queue_depth = 0;
  int64_t latency_mean_us = 0;
  int64_t latency_max_us = 0;
  int64_t frames_tracked = 0;
  int64_t tracking_lost = 0;
  int64_t target_moving = 0;
  int64_t keyframes = 0;
  int32_t tracks = 0;
  int32_t segments = 0;
  int32_t segments_used = 0;
  /// Why each of the newest segments began; EncodeStatus sends the last kMaxStatusSegmentReasons.
  std::vector<std::string> segment_reasons;
};

/// The most segment reasons status_t carries (the newest).
constexpr size_t kMaxStatusSegmentReasons = 16;

/// handeye.command_t as a plain struct.
struct CommandMessage {
  enum class Command : int8_t { kReset = 0, kSave = 1, kPause = 2, kResume = 3 };
  int64_t utime = 0;
  int64_t request_id = 0;
  Command command = Command::kSave;
};
const char* ToString(CommandMessage::Command command);

/// Encoders (fingerprint included). Never throw for finite or non-finite values alike.
std::vector<uint8_t> EncodeEstimate(const EstimateMessage& message);
std::vector<uint8_t> EncodeConditioning(const ConditioningMessage& message);
std::vector<uint8_t> EncodeStatus(const StatusMessage& message);
std::vector<uint8_t> EncodeCommand(const CommandMessage& message);

/// Decoders: kMalformed for a wrong fingerprint or size (estimate_t, conditioning_t and
/// command_t have fixed sizes; status_t must be decoded to its last byte), kInvalid for an
/// enum code outside its constants. Never throw.
DecodeResult<EstimateMessage> DecodeEstimate(const uint8_t* data, size_t size);
DecodeResult<ConditioningMessage> DecodeConditioning(const uint8_t* data, size_t size);
DecodeResult<StatusMessage> DecodeStatus(const uint8_t* data, size_t size);
DecodeResult<CommandMessage> DecodeCommand(const uint8_t* data, size_t size);

/// The one place where a core result becomes what is published (these, and
/// io::MakeCalibrationReport for calibration.json): X, covariance, residuals and scale from
/// the calibration's solution, the solver from whether it was refined, pair and station
/// counts from its used and rejected stations; the sigmas are the square roots of the
/// covariance diagonal (NaN where the covariance is NaN). `status`, stamps, sequence and the
/// next-motion advice are the daemon's.
EstimateMessage MakeEstimateMessage(const core::Calibration& calibration, core::Setup setup,
                                    bool known_scale, EstimateStatus status);
ConditioningMessage MakeConditioningMessage(const core::HandEyeSolution& solution,
                                            bool known_scale);

}  // namespace handeye::io
