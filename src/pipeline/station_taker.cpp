#include "handeye/pipeline/station_taker.h"

#include <cmath>
#include <cstdlib>
#include <exception>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "handeye/core/error.h"
#include "handeye/core/lie.h"
#include "handeye/vision/apriltag_detector.h"
#include "handeye/vision/image_codec.h"
#include "handeye/vision/target_detector.h"

namespace handeye::pipeline {

namespace {

void CheckGate(double max_reprojection_rms_px) {
  if (!(max_reprojection_rms_px > 0.0) || !std::isfinite(max_reprojection_rms_px)) {
    throw std::invalid_argument("max_reprojection_rms_px must be a positive number");
  }
}

// Empty when the image fits the camera, else why not.
std::string SizeMismatch(const vision::GrayImage& image, const vision::CameraModel& camera) {
  if (image.width == camera.width && image.height == camera.height) return {};
  return "image " + std::to_string(image.width) + "x" + std::to_string(image.height) +
         " but the camera is " + std::to_string(camera.width) + "x" +
         std::to_string(camera.height);
}

// A found pose, and the correspondences it came from, through the reprojection gate, with the
// shape of its covariance.
FrontEndObservation Gated(const vision::CameraModel& camera, const Eigen::Isometry3d& T_cam_ref,
                          double rms_px, double gate_px, std::vector<Eigen::Vector3d> object_points,
                          std::vector<Eigen::Vector2d> image_points) {
  FrontEndObservation out;
  if (!(rms_px <= gate_px)) {
    out.message = "reprojection error " + std::to_string(rms_px) + " px above the gate of " +
                  std::to_string(gate_px) + " px";
    return out;
  }
  out.found = true;
  out.T_cam_ref = T_cam_ref;
  out.reprojection_rms_px = rms_px;
  out.camera_covariance = vision::PoseCovarianceShape(camera, T_cam_ref, object_points);
  out.object_points = std::move(object_points);
  out.image_points = std::move(image_points);
  return out;
}

FrontEndObservation NotFound(std::string message) {
  FrontEndObservation out;
  out.message = std::move(message);
  return out;
}

}  // namespace

ChessboardFrontEnd::ChessboardFrontEnd(const vision::ChessboardTarget& target,
                                       const vision::CameraModel& camera,
                                       double max_reprojection_rms_px)
    : target_(target), camera_(camera), max_reprojection_rms_px_(max_reprojection_rms_px) {
  target_.Validate();
  camera_.Validate();
  CheckGate(max_reprojection_rms_px_);
}

FrontEndObservation ChessboardFrontEnd::Observe(const vision::GrayImage& image) {
  std::string mismatch = SizeMismatch(image, camera_);
  if (!mismatch.empty()) return NotFound(std::move(mismatch));
  const vision::TargetObservation obs = vision::DetectChessboard(image, target_, camera_);
  if (!obs.found) return NotFound(obs.message);
  return Gated(camera_, obs.T_cam_target, obs.reprojection_rms_px, max_reprojection_rms_px_,
               target_.InnerCorners(), obs.corners);
}

std::unique_ptr<vision::CornerTracker> ChessboardFrontEnd::MakeTracker(
    const vision::CornerTrackerOptions& options) const {
  return std::make_unique<vision::CornerTracker>(camera_, max_reprojection_rms_px_, options);
}

AprilTagFrontEnd::AprilTagFrontEnd(const vision::AprilTagBoard& board,
                                   const vision::CameraModel& camera,
                                   double max_reprojection_rms_px)
    : board_(board), camera_(camera), max_reprojection_rms_px_(max_reprojection_rms_px) {
  board_.Validate();
  camera_.Validate();
  CheckGate(max_reprojection_rms_px_);
}

FrontEndObservation AprilTagFrontEnd::Observe(const vision::GrayImage& image) {
  std::string mismatch = SizeMismatch(image, camera_);
  if (!mismatch.empty()) return NotFound(std::move(mismatch));
  const vision::AprilTagBoardObservation obs = vision::DetectAprilTagBoard(image, board_, camera_);
  if (!obs.found) return NotFound(obs.message);
  if (obs.ambiguous) {
    return NotFound("ambiguous pose of the one tag seen (id " + std::to_string(obs.tag_ids.front()) +
                    "): the two planar solutions' errors differ by a factor " +
                    std::to_string(obs.ambiguity_ratio) + " < " +
                    std::to_string(vision::kAprilTagAmbiguityRatio));
  }
  return Gated(camera_, obs.T_cam_board, obs.reprojection_rms_px, max_reprojection_rms_px_,
               obs.object_points, obs.image_points);
}

std::unique_ptr<vision::CornerTracker> AprilTagFrontEnd::MakeTracker(
    const vision::CornerTrackerOptions& options) const {
  return std::make_unique<vision::CornerTracker>(camera_, max_reprojection_rms_px_, options);
}

vision::PointTrackerOptions MakePointTrackerOptions(const io::Scenario& config) {
  const io::DaemonSettings& d = config.daemon;
  vision::PointTrackerOptions tracking;
  tracking.max_tracks = d.points_max;
  tracking.min_tracks = d.points_min;
  tracking.window_px = d.points_window_px;
  tracking.coarse_window_px = d.points_coarse_window_px;
  tracking.min_corner_strength = d.points_min_corner_strength;
  tracking.camera = config.camera.model;
  tracking.max_parallax_px = d.points_max_parallax_px;
  tracking.Validate();
  return tracking;
}

std::unique_ptr<FrontEnd> MakeTargetFrontEnd(const io::Scenario& config) {
  const bool chessboard = !config.scene.chessboards.empty();
  const bool board = !config.scene.apriltag_boards.empty();
  if (chessboard && board) {
    throw std::invalid_argument(config.path +
                                ": the scene has both chessboards and apriltag_boards: target "
                                "mode needs one target; remove one of them");
  }
  if (board) {
    return std::make_unique<AprilTagFrontEnd>(config.scene.apriltag_boards.front().board,
                                              config.camera.model,
                                              config.daemon.max_reprojection_px);
  }
  if (!chessboard) {
    throw std::invalid_argument(config.path +
                                ": scene.chessboards and scene.apriltag_boards are empty: target "
                                "mode needs the geometry of a chessboard or an AprilTag board");
  }
  return std::make_unique<ChessboardFrontEnd>(config.scene.chessboards.front().target,
                                              config.camera.model,
                                              config.daemon.max_reprojection_px);
}

void StationPolicy::Validate() const {
  auto fail = [](const std::string& what) { throw std::invalid_argument(what); };
  if (still_window_us <= 0) fail("still_window_us must be positive");
  if (!(still_tolerance_rad > 0.0) || !std::isfinite(still_tolerance_rad)) {
    fail("still_tolerance_rad must be a positive number");
  }
  if (settle_us < 0) fail("settle_us must be >= 0");
  if (!(min_rotation_deg >= 0.0) || !std::isfinite(min_rotation_deg)) {
    fail("min_rotation_deg must be a number >= 0");
  }
  if (!(min_translation_m >= 0.0) || !std::isfinite(min_translation_m)) {
    fail("min_translation_m must be a number >= 0");
  }
  if (detection_tries < 1) fail("detection_tries must be >= 1");
  if (max_pending_frames < 1) fail("max_pending_frames must be >= 1");
  if (joint_capacity < 2) fail("joint_capacity must be >= 2");
  if (max_gap_us <= 0) fail("max_gap_us must be positive");
  if (std::llabs(time_offset_us) > 3'600'000'000LL) fail("time_offset_us must be within an hour");
  if (!(target_still_px > 0.0) || !std::isfinite(target_still_px)) {
    fail("target_still_px must be a positive number");
  }
  if (redetect_every_frames < 1) fail("redetect_every_frames must be >= 1");
  if (!(moving_keyframe_rotation_deg >= 0.0) || !std::isfinite(moving_keyframe_rotation_deg)) {
    fail("moving_keyframe_rotation_deg must be a number >= 0");
  }
  if (!(moving_keyframe_translation_m >= 0.0) || !std::isfinite(moving_keyframe_translation_m)) {
    fail("moving_keyframe_translation_m must be a number >= 0");
  }
  try {
    tracker.Validate();
  } catch (const std::invalid_argument& e) {
    fail(std::string("tracker.") + e.what());
  }
}

namespace {

robot::JointPoseBuffer::Options BufferOptions(const StationPolicy& policy) {
  robot::JointPoseBuffer::Options o;
  o.capacity = policy.joint_capacity;
  o.max_gap_us = policy.max_gap_us;
  return o;
}

}  // namespace

StationTaker::StationTaker(const robot::SerialChain& chain, std::unique_ptr<FrontEnd> front_end,
                           const StationPolicy& policy)
    : buffer_(chain, BufferOptions(policy)), front_end_(std::move(front_end)), policy_(policy) {
  HANDEYE_CHECK(front_end_ != nullptr, "StationTaker needs a front end");
  policy_.Validate();
  if (policy_.track_target) {
    tracker_ = front_end_->MakeTracker(policy_.tracker);
    if (!tracker_) {
      throw std::invalid_argument(std::string("track_target: the ") + front_end_->Name() +
                                  " front end has no points to track");
    }
    // The first judged frame tries a full detection.
    frames_since_detection_ = policy_.redetect_every_frames;
  }
}

StationTaker::StationTaker(const robot::SerialChain& chain, const vision::PointTrackerOptions& tracking,
                           const StationPolicy& policy)
    : buffer_(chain, BufferOptions(policy)),
      policy_(policy),
      points_(std::make_unique<vision::PointTracker>(tracking)) {
  policy_.Validate();
}

const FrontEnd& StationTaker::front_end() const {
  HANDEYE_CHECK(front_end_ != nullptr, "StationTaker::front_end: the targetless mode has none");
  return *front_end_;
}

robot::JointRejection StationTaker::AddJointState(const robot::JointState& state) {
  const robot::JointRejection r = buffer_.Add(state);
  if (r == robot::JointRejection::kNone) {
    ++counters_.joint_states_accepted;
  } else {
    ++counters_.joint_states_rejected;
  }
  return r;
}

void StationTaker::AddImage(const vision::EncodedImage& image) {
  ++counters_.frames;
  if (image.utime <= last_frame_utime_) {
    ++counters_.frames_out_of_order;
    return;
  }
  last_frame_utime_ = image.utime;
  if (static_cast<int>(pending_.size()) >= policy_.max_pending_frames) {
    pending_.pop_front();
    ++counters_.frames_dropped;
  }
  pending_.push_back({image.utime + policy_.time_offset_us, image});
}

StationTaker::Stillness StationTaker::Judge(int64_t t) {
  if (buffer_.JointsAt(t, &q_at_) != robot::PoseStatus::kOk) return Stillness::kUnknown;
  const int64_t w = policy_.still_window_us;
  Stillness verdict = Stillness::kStill;
  for (const int64_t dt : {-w, -w / 2, w / 2, w}) {
    if (buffer_.JointsAt(t + dt, &q_near_) != robot::PoseStatus::kOk) return Stillness::kUnknown;
    if ((q_near_ - q_at_).cwiseAbs().maxCoeff() > policy_.still_tolerance_rad) {
      verdict = Stillness::kMoving;
    }
  }
  return verdict;
}

bool StationTaker::MovedEnough(const Eigen::Isometry3d& T_base_ee) const {
  if (!last_station_pose_) return true;
  const Eigen::Isometry3d d = last_station_pose_->inverse() * T_base_ee;
  const double angle_deg = core::RotationAngle(d.linear()) * 180.0 / M_PI;
  return angle_deg >= policy_.min_rotation_deg ||
         d.translation().norm() >= policy_.min_translation_m;
}

bool StationTaker::DecodeFrame(const PendingFrame& frame, vision::GrayImage* gray) {
  try {
    *gray = vision::Decode(frame.image);
  } catch (const std::exception& e) {
    ++counters_.frames_undecodable;
    last_not_found_ = e.what();
    return false;
  }
  return true;
}

FrontEndObservation StationTaker::Detect(const vision::GrayImage& gray) {
  ++counters_.detections;
  frames_since_detection_ = 0;
  FrontEndObservation obs = front_end_->Observe(gray);
  last_found_ = obs.found;
  if (!obs.found) last_not_found_ = obs.message;
  return obs;
}

bool StationTaker::TargetStill(const vision::GrayImage& gray, bool arm_still) {
  ++frames_since_detection_;
  if (tracker_->tracking()) {
    const vision::TrackedPose track = tracker_->Track(gray);
    last_found_ = track.tracking;
    if (track.tracking) {
      ++counters_.frames_tracked;
      if (track.motion_rms_px <= policy_.target_still_px) return true;
      if (arm_still) ++counters_.target_moving;
      return false;
    }
    ++counters_.tracking_lost;
    last_not_found_ = track.message;
  }
  // Lost: a full detection at most every redetect_every_frames frames keeps the frame cost
  // bounded. A frame that restarts the tracker may begin a still period.
  if (frames_since_detection_ < policy_.redetect_every_frames) return false;
  const FrontEndObservation obs = Detect(gray);
  if (!obs.found) return false;
  tracker_->Start(gray, obs.object_points, obs.image_points);
  return true;
}

void StationTaker::HandleFrame(PendingFrame* frame, std::vector<core::Station>* stations) {
  Stillness stillness = Judge(frame->robot_utime);
  if (stillness == Stillness::kUnknown) {
    // Neither extends nor ends a still period.
    ++counters_.frames_no_pose;
    return;
  }
  // Decoded once: here for every judged frame when tracking, else below for a station frame.
  vision::GrayImage gray;
  if (tracker_) {
    if (!DecodeFrame(*frame, &gray)) return;
    if (!TargetStill(gray, stillness == Stillness::kStill)) stillness = Stillness::kMoving;
  }
  if (stillness == Stillness::kMoving) {
    EndStillPeriod();
    return;
  }
  if (!still_since_) still_since_ = frame->robot_utime;
  if (period_done_ || frame->robot_utime - *still_since_ < policy_.settle_us) return;

  const robot::PoseAtResult pose = buffer_.PoseAt(frame->robot_utime);
  if (pose.status != robot::PoseStatus::kOk) {  // judged still, so joints are around it
    ++counters_.frames_no_pose;
    return;
  }
  if (!MovedEnough(pose.T_base_ee)) {
    ++counters_.too_close;
    period_done_ = true;
    return;
  }
  if (!tracker_ && !DecodeFrame(*frame, &gray)) return;
  ++period_tries_;
  const FrontEndObservation obs = Detect(gray);
  if (!obs.found) {
    if (period_tries_ >= policy_.detection_tries) {
      ++counters_.target_not_found;
      period_done_ = true;
    }
    return;
  }
  if (tracker_) tracker_->Start(gray, obs.object_points, obs.image_points);
  core::Station station;
  station.utime = frame->robot_utime;
  station.T_base_ee = pose.T_base_ee;
  station.T_cam_ref = obs.T_cam_ref;
  station.camera_covariance = obs.camera_covariance;
  stations->push_back(station);
  ++counters_.stations;
  last_station_pose_ = pose.T_base_ee;
  period_done_ = true;
}

void StationTaker::EndStillPeriod() {
  if (still_since_ && !period_done_ && period_tries_ > 0) ++counters_.target_not_found;
  still_since_.reset();
  period_done_ = false;
  period_tries_ = 0;
}

void StationTaker::HandleTargetlessFrame(PendingFrame* frame, std::vector<Keyframe>* keyframes) {
  // Every frame is tracked, judged or not, so that the tracks run through the moves.
  vision::GrayImage gray;
  if (!DecodeFrame(*frame, &gray)) return;
  const std::vector<vision::Track>& tracks = points_->Process(gray, frame->image.utime);
  counters_.tracks_detected += points_->last_frame().detected;
  last_track_count_ = static_cast<int>(tracks.size());
  last_found_ = !tracks.empty();
  if (tracks.empty()) {
    ++counters_.tracking_lost;
    last_not_found_ = points_->last_frame().held ? "no point tracked (a frame that lost most tracks at once, held)"
                                                 : "no point tracked";
  } else {
    ++counters_.frames_tracked;
  }
  const Stillness stillness = Judge(frame->robot_utime);
  const robot::PoseAtResult pose = stillness == Stillness::kUnknown
                                       ? robot::PoseAtResult{}
                                       : buffer_.PoseAt(frame->robot_utime);
  if (stillness == Stillness::kUnknown || pose.status != robot::PoseStatus::kOk) {
    ++counters_.frames_no_pose;
    return;
  }
  auto take = [&](bool still) {
    keyframes->push_back({frame->robot_utime, pose.T_base_ee, points_->Anchor(), still});
    ++counters_.keyframes;
    counters_.stations += still;
    last_station_pose_ = pose.T_base_ee;
  };
  if (stillness == Stillness::kMoving) {
    EndStillPeriod();
    if (tracks.empty()) return;
    if (!last_station_pose_) {  // a routine that never stops starts on the moving arm
      if (policy_.moving_keyframe_rotation_deg > 0.0 || policy_.moving_keyframe_translation_m > 0.0) take(false);
      return;
    }
    const Eigen::Isometry3d d = last_station_pose_->inverse() * pose.T_base_ee;
    const double angle_deg = core::RotationAngle(d.linear()) * 180.0 / M_PI;
    const bool turned = policy_.moving_keyframe_rotation_deg > 0.0 &&
                        angle_deg >= policy_.moving_keyframe_rotation_deg;
    const bool moved = policy_.moving_keyframe_translation_m > 0.0 &&
                       d.translation().norm() >= policy_.moving_keyframe_translation_m;
    if (turned || moved) take(false);
    return;
  }
  if (!still_since_) still_since_ = frame->robot_utime;
  if (period_done_ || frame->robot_utime - *still_since_ < policy_.settle_us) return;
  if (!MovedEnough(pose.T_base_ee)) {
    ++counters_.too_close;
    period_done_ = true;
    return;
  }
  ++period_tries_;
  if (tracks.empty()) {  // a dark frame: the next still frames may see again
    if (period_tries_ >= policy_.detection_tries) {
      ++counters_.target_not_found;
      period_done_ = true;
    }
    return;
  }
  take(true);
  period_done_ = true;
}

void StationTaker::Process(std::vector<core::Station>* stations, std::vector<Keyframe>* keyframes) {
  HANDEYE_CHECK(!points_ || keyframes != nullptr, "StationTaker::Process: the targetless mode gives keyframes");
  while (!pending_.empty()) {
    PendingFrame& frame = pending_.front();
    // Its stillness needs the joints up to t + w.
    if (buffer_.Size() == 0 || buffer_.LastUtime() < frame.robot_utime + policy_.still_window_us) {
      return;
    }
    if (points_) {
      HandleTargetlessFrame(&frame, keyframes);
    } else {
      HandleFrame(&frame, stations);
    }
    pending_.pop_front();
  }
}

void StationTaker::Restart() {
  still_since_.reset();
  period_done_ = false;
  period_tries_ = 0;
  last_station_pose_.reset();
}

}  // namespace handeye::pipeline
