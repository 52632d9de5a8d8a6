#pragma once

#include <cstdint>
#include <deque>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/motion.h"
#include "handeye/io/scenario_file.h"
#include "handeye/robot/joint_pose_buffer.h"
#include "handeye/robot/joint_state.h"
#include "handeye/robot/kinematics.h"
#include "handeye/vision/camera_model.h"
#include "handeye/vision/corner_tracker.h"
#include "handeye/vision/image.h"
#include "handeye/vision/point_tracker.h"
#include "handeye/vision/scene.h"

namespace handeye::pipeline {

/// What a front end saw in one image: the pose of the reference (target) in the camera.
struct FrontEndObservation {
  bool found = false;
  std::string message;  ///< why not found
  Eigen::Isometry3d T_cam_ref = Eigen::Isometry3d::Identity();
  double reprojection_rms_px = 0.0;
  /// The correspondences behind T_cam_ref, for a tracker to start from: target points in the
  /// ref frame (coplanar, z = 0) and their pixels, in the same order. Empty when not found.
  std::vector<Eigen::Vector3d> object_points;
  std::vector<Eigen::Vector2d> image_points;
  /// The shape of T_cam_ref's covariance per unit pixel variance (vision::PoseCovarianceShape
  /// of the correspondences), for core::Station::camera_covariance; zero when not found.
  Eigen::Matrix<double, 6, 6> camera_covariance = Eigen::Matrix<double, 6, 6>::Zero();
};

/// The replaceable stage that turns an image into a camera pose: a calibration target today,
/// point tracking and reconstruction up to scale in the targetless mode.
class FrontEnd {
 public:
  virtual ~FrontEnd() = default;
  /// Observes one decoded image. Never throws for image content.
  virtual FrontEndObservation Observe(const vision::GrayImage& image) = 0;
  /// "chessboard", ... for logs and status.
  virtual const char* Name() const = 0;
  /// A tracker of this front end's observations (started from their object_points and
  /// image_points) with its camera and reprojection gate; nullptr when its observations carry
  /// no points to track. Throws std::invalid_argument for invalid options.
  virtual std::unique_ptr<vision::CornerTracker> MakeTracker(
      const vision::CornerTrackerOptions& options) const = 0;
};

/// A chessboard seen through the camera model (vision::DetectChessboard), with a gate on the
/// reprojection error.
class ChessboardFrontEnd final : public FrontEnd {
 public:
  /// Throws std::invalid_argument when the target or camera is invalid or the gate is not
  /// positive.
  ChessboardFrontEnd(const vision::ChessboardTarget& target, const vision::CameraModel& camera,
                     double max_reprojection_rms_px);
  FrontEndObservation Observe(const vision::GrayImage& image) override;
  const char* Name() const override { return "chessboard"; }
  std::unique_ptr<vision::CornerTracker> MakeTracker(
      const vision::CornerTrackerOptions& options) const override;

 private:
  vision::ChessboardTarget target_;
  vision::CameraModel camera_;
  double max_reprojection_rms_px_;
};

/// An AprilTag board seen through the camera model (vision::DetectAprilTagBoard), with the
/// same gate on the reprojection error; a pose the detector flags as ambiguous (one tag seen,
/// IPPE's two solutions within a factor 1.5 of each other) is not used.
class AprilTagFrontEnd final : public FrontEnd {
 public:
  /// Throws std::invalid_argument when the board or camera is invalid or the gate is not
  /// positive.
  AprilTagFrontEnd(const vision::AprilTagBoard& board, const vision::CameraModel& camera,
                   double max_reprojection_rms_px);
  FrontEndObservation Observe(const vision::GrayImage& image) override;
  const char* Name() const override { return "apriltag_board"; }
  std::unique_ptr<vision::CornerTracker> MakeTracker(
      const vision::CornerTrackerOptions& options) const override;

 private:
  vision::AprilTagBoard board_;
  vision::CameraModel camera_;
  double max_reprojection_rms_px_;
};

/// The front end of a configuration's target: its first chessboard, or its first AprilTag board
/// when it has no chessboard, with the camera and the daemon section's max_reprojection_px.
/// The one place that choice is made (handeyed, calibrate --log). Throws std::invalid_argument
/// naming config.path when the scene has neither target, or both (the target frame would
/// depend on a rule the user may not know).
std::unique_ptr<FrontEnd> MakeTargetFrontEnd(const io::Scenario& config);

/// The targetless point tracker's options from the daemon section (points_max, points_min,
/// points_window_px, points_coarse_window_px); the one place for handeyed and calibrate --log.
vision::PointTrackerOptions MakePointTrackerOptions(const io::Scenario& config);

/// When a station is taken from the streams. Times in microseconds on the robot clock.
struct StationPolicy {
  /// Added to every image stamp to express it on the robot clock.
  int64_t time_offset_us = 0;
  /// The arm counts as still at t when the joints at t - w, t - w/2, t + w/2 and t + w
  /// (w = still_window_us) all lie within still_tolerance_rad (rad or m) of those at t.
  int64_t still_window_us = 100'000;
  double still_tolerance_rad = 2e-4;
  /// A station is taken once the arm has been still this long ...
  int64_t settle_us = 300'000;
  /// ... and has moved at least this much (either) since the previous station.
  double min_rotation_deg = 2.0;
  double min_translation_m = 0.01;
  /// Still frames of one still period on which detection is tried before it counts as not
  /// found.
  int detection_tries = 5;
  /// Frames waiting for the joint states that judge their stillness; the oldest is dropped
  /// (and counted) beyond this.
  int max_pending_frames = 64;
  /// Joint states held, and the largest interval interpolated across.
  int joint_capacity = 2048;
  int64_t max_gap_us = 20'000;
  /// Tracking the target between full detections. Off: the arm alone judges stillness and
  /// the front end runs only on frames that can become stations. On: every frame whose
  /// stillness is judged is decoded and its target tracked (vision::CornerTracker, started
  /// from the last full detection); the target counts as still in a frame when its tracked
  /// points moved at most target_still_px (RMS) since the previous frame, and a station
  /// needs the arm and the target still for settle_us. While tracking is lost, a full
  /// detection is tried at most every redetect_every_frames judged frames.
  bool track_target = false;
  double target_still_px = 0.3;
  int redetect_every_frames = 10;
  vision::CornerTrackerOptions tracker;
  /// Targetless (the StationTaker built with point-tracker options): besides the keyframes
  /// with the arm still (a station: settled, and moved min_rotation_deg or min_translation_m
  /// since the last keyframe), keyframes on the moving arm each time the flange has turned
  /// this much or moved this much since the last keyframe (0 for both: none on the moving
  /// arm). Interpolating the flange pose on a moving arm needs the time offset right.
  double moving_keyframe_rotation_deg = 4.0;
  double moving_keyframe_translation_m = 0.03;
  /// Throws std::invalid_argument naming the field.
  void Validate() const;
};

/// What happened to the input, by kind.
struct StationTakerCounters {
  int64_t joint_states_accepted = 0;
  int64_t joint_states_rejected = 0;   ///< by the kinematics (names, counts, NaN, limits, time)
  int64_t frames = 0;                  ///< images given
  int64_t frames_dropped = 0;          ///< pending frames dropped, oldest first
  int64_t frames_no_pose = 0;          ///< stillness could not be judged (no joints around)
  int64_t frames_out_of_order = 0;     ///< stamp not after the previous frame's
  int64_t frames_undecodable = 0;      ///< the pixels could not be decoded
  int64_t detections = 0;              ///< front-end runs
  int64_t target_not_found = 0;        ///< still periods without a usable observation
  int64_t too_close = 0;               ///< still periods too near the previous station
  int64_t stations = 0;
  // With track_target:
  int64_t frames_tracked = 0;   ///< frames in which the target (targetless: any point) was tracked
  int64_t tracking_lost = 0;    ///< frames in which tracking was lost (targetless: no point left)
  int64_t target_moving = 0;    ///< frames with the arm still and the tracked target moving
  // Targetless:
  int64_t keyframes = 0;        ///< keyframes taken (stations counts those with the arm still)
  int64_t tracks_detected = 0;  ///< new point tracks started
};

/// A keyframe of the targetless mode: the point tracks of one frame and the flange pose at it,
/// for the reconstruction (pipeline::KeyframeReconstruction).
struct Keyframe {
  int64_t utime = 0;  ///< robot clock, microseconds
  Eigen::Isometry3d T_base_ee = Eigen::Isometry3d::Identity();
  std::vector<vision::Track> tracks;
  bool still = false;  ///< taken with the arm still (else on the moving arm)
};

/// Turns joint states and images into stations, on line: robot poses from the joints
/// (JointPoseBuffer: joints interpolated at the image stamp, then forward kinematics), the
/// stillness of each frame judged once the joints around it have arrived, and one station
/// per still period: the first frame after the arm has been still for settle_us with a
/// usable observation, provided the arm moved enough since the previous station. Without
/// tracking the front end runs only on frames that can become stations; with
/// StationPolicy::track_target every judged frame is tracked, the target too must be still,
/// and the full detection on the station frame restarts the tracker. No threads, no clocks:
/// the caller feeds it. Allocates only when a frame is queued (its bytes), when a frame is
/// decoded and tracked, and when the front end runs.
class StationTaker {
 public:
  /// Precondition (aborts): front_end not null. Throws std::invalid_argument for an invalid
  /// policy, or for track_target with a front end that has no tracker.
  StationTaker(const robot::SerialChain& chain, std::unique_ptr<FrontEnd> front_end,
               const StationPolicy& policy);
  /// The targetless mode: every frame is decoded and its points tracked (vision::PointTracker,
  /// frames in stamp order, those that are judged or not), and keyframes come out instead of
  /// stations: one per still period (settled, moved enough since the last keyframe) and on
  /// the moving arm (StationPolicy::moving_keyframe_*). Throws std::invalid_argument for an
  /// invalid policy or tracker options.
  StationTaker(const robot::SerialChain& chain, const vision::PointTrackerOptions& tracking,
               const StationPolicy& policy);

  /// Adds one joint state; a rejected one is counted and changes nothing.
  robot::JointRejection AddJointState(const robot::JointState& state);
  /// The last rejection's reason.
  const std::string& LastJointRejection() const { return buffer_.LastRejectionMessage(); }
  /// Queues one image (stamped on the camera clock). Frames whose stamp is not after the
  /// previous frame's are counted and dropped.
  void AddImage(const vision::EncodedImage& image);
  /// Judges every queued frame whose joints have arrived; appends the stations taken (target
  /// mode) or the keyframes (targetless; precondition, aborts: keyframes not null).
  void Process(std::vector<core::Station>* stations, std::vector<Keyframe>* keyframes = nullptr);
  bool targetless() const { return points_ != nullptr; }
  /// Targetless: the tracks in the last frame tracked.
  int LastTrackCount() const { return last_track_count_; }

  /// Forgets the previous station and the current still period (after a reset).
  void Restart();

  const StationTakerCounters& counters() const { return counters_; }
  int PendingFrames() const { return static_cast<int>(pending_.size()); }
  /// Whether the last front-end run found its target or, with track_target, whether the
  /// last tracked frame kept it, whichever came last (nullopt before either).
  std::optional<bool> LastObservationFound() const { return last_found_; }
  const std::string& LastNotFoundMessage() const { return last_not_found_; }
  /// Precondition (aborts): not targetless().
  const FrontEnd& front_end() const;

 private:
  enum class Stillness { kMoving, kStill, kUnknown };
  struct PendingFrame {
    int64_t robot_utime;
    vision::EncodedImage image;
  };
  Stillness Judge(int64_t robot_utime);
  void HandleFrame(PendingFrame* frame, std::vector<core::Station>* stations);
  void HandleTargetlessFrame(PendingFrame* frame, std::vector<Keyframe>* keyframes);
  // Ends the current still period (the arm or the target moved).
  void EndStillPeriod();
  bool MovedEnough(const Eigen::Isometry3d& T_base_ee) const;
  // Decodes the frame's pixels; false (counted) when they cannot be decoded.
  bool DecodeFrame(const PendingFrame& frame, vision::GrayImage* gray);
  // Runs the front end, counted and remembered for LastObservationFound.
  FrontEndObservation Detect(const vision::GrayImage& gray);
  // Tracks the target into the frame, or restarts a lost track; whether it counts as still.
  bool TargetStill(const vision::GrayImage& gray, bool arm_still);

  robot::JointPoseBuffer buffer_;
  std::unique_ptr<FrontEnd> front_end_;
  StationPolicy policy_;
  std::unique_ptr<vision::CornerTracker> tracker_;  // with track_target only
  std::unique_ptr<vision::PointTracker> points_;    // targetless only
  int last_track_count_ = 0;
  int frames_since_detection_ = 0;
  std::deque<PendingFrame> pending_;
  int64_t last_frame_utime_ = std::numeric_limits<int64_t>::min();
  // The current still period.
  std::optional<int64_t> still_since_;
  bool period_done_ = false;
  int period_tries_ = 0;
  std::optional<Eigen::Isometry3d> last_station_pose_;  // targetless: of the last keyframe
  std::optional<bool> last_found_;
  std::string last_not_found_;
  Eigen::VectorXd q_at_, q_near_;
  StationTakerCounters counters_;
};

}  // namespace handeye::pipeline
