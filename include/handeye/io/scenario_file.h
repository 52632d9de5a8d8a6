#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/motion.h"
#include "handeye/io/pose_file.h"
#include "handeye/robot/joint_trajectory.h"
#include "handeye/robot/kinematics.h"
#include "handeye/vision/camera_model.h"
#include "handeye/vision/image.h"
#include "handeye/vision/render_options.h"
#include "handeye/vision/scene.h"

namespace handeye::io {

/// Which robot, as a scenario or a daemon configuration names it (YAML section `robot`).
struct RobotConfig {
  enum class Source { kDh, kUrdf };
  Source source = Source::kDh;
  robot::DhTable dh;          ///< when source == kDh
  std::string urdf_path;      ///< when source == kUrdf; resolved against the YAML file's folder
  std::string base_link;      ///< URDF chain start
  std::string tip_link;       ///< URDF chain end (the flange)
  Eigen::Isometry3d T_flange_tool = Eigen::Isometry3d::Identity();  ///< optional fixed tool
};

/// The serial chain the configuration describes (tool included). Throws
/// robot::KinematicsError or std::invalid_argument naming what is wrong.
robot::SerialChain BuildChain(const RobotConfig& config);

/// The simulated joint-state stream (YAML section `joint_states`).
struct JointStreamConfig {
  std::string channel = "JOINT_STATES";
  double rate_hz = 250.0;
  double encoder_noise_rad = 0.0;  ///< Gaussian, 1 sigma, added per joint per message (m for prismatic)
};

/// The simulated camera (YAML section `camera`).
struct CameraStreamConfig {
  vision::CameraModel model;
  vision::RenderOptions render;
  std::string channel = "CAMERA";
  vision::PixelFormat format = vision::PixelFormat::kMjpeg;
  int jpeg_quality = 90;
  double frame_rate_hz = 30.0;
  /// Camera stamp minus robot-clock time of the same instant, microseconds.
  int64_t clock_offset_us = 0;
  /// Per-frame exposure gain ~ N(render.exposure_gain, exposure_noise) (relative, 1 sigma).
  double exposure_noise = 0.0;
  /// Probability that a frame is lost (never published).
  double drop_probability = 0.0;
};

/// A chessboard, AprilTag, AprilTag board or textured object placed in the scene frame `ref`.
struct ChessboardPlacement {
  vision::ChessboardTarget target;
  Eigen::Isometry3d T_ref_target = Eigen::Isometry3d::Identity();
};
struct AprilTagPlacement {
  vision::AprilTagTarget target;
  Eigen::Isometry3d T_ref_target = Eigen::Isometry3d::Identity();
};
/// An AprilTag board (vision::AprilTagBoard) placed in ref: T_ref_board is its frame's pose.
struct AprilTagBoardPlacement {
  vision::AprilTagBoard board;
  Eigen::Isometry3d T_ref_board = Eigen::Isometry3d::Identity();
};
struct TexturedObject {
  bool is_box = true;              ///< a box (size_m = x, y, z) or a plane (size_m = x, y)
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();
  /// The object's centre and axes in ref (a plane spans x and y of its frame).
  Eigen::Isometry3d T_ref_object = Eigen::Isometry3d::Identity();
  uint64_t texture_seed = 0;
};

/// The scene (YAML section `scene`). `ref` is the scene frame: fixed in the robot base for
/// eye-in-hand, riding on the flange for eye-to-hand.
struct SceneConfig {
  /// T_base_ref (eye-in-hand) or T_ee_ref (eye-to-hand); when not given, the scene is placed
  /// view_distance_m in front of the camera at the home configuration, facing it.
  bool has_pose = false;
  Eigen::Isometry3d T_hand_ref = Eigen::Isometry3d::Identity();
  double view_distance_m = 0.5;
  std::vector<ChessboardPlacement> chessboards;
  std::vector<AprilTagPlacement> apriltags;
  std::vector<AprilTagBoardPlacement> apriltag_boards;
  std::vector<TexturedObject> objects;
  int background = 128;  ///< grey level where nothing is hit
};

/// Motion presets: the cases of the paper's Table 1 and a typical calibration routine.
enum class MotionPreset {
  kNone,                ///< explicit joint waypoints
  kGeneral,             ///< rotations about varied axes with translations: everything observable
  kPureTranslation,     ///< constant flange orientation: R_X only
  kPureRotation,        ///< rotations about the flange origin: R_X, t_X decoupled
  kSingleAxis,          ///< rotations about one base axis (planar motion): t_X up to a line
  kCalibrationRoutine,  ///< 15-20 well-spread views of the scene with dwell
};
/// "none", "general", "pure_translation", "pure_rotation", "single_axis", "calibration_routine".
const char* ToString(MotionPreset preset);

/// Where a list of joint values was written, and in which unit its revolute joints are
/// (degrees for `home_deg` / `q_deg`); resolved by ResolveTrajectory.
struct JointValuesSource {
  int line = 0;
  bool degrees = false;
};

/// The robot motion (YAML section `trajectory`). Joint values are as written until
/// ResolveTrajectory has converted them with the robot's joint types.
struct TrajectoryConfig {
  robot::TrajectoryProfile profile = robot::TrajectoryProfile::kQuintic;
  Eigen::VectorXd home;               ///< joints: the start and the preset's centre
  JointValuesSource home_source;
  MotionPreset preset = MotionPreset::kCalibrationRoutine;
  int stations = 15;                  ///< preset stations after home
  double move_s = 2.0;                ///< preset: time per move
  double dwell_s = 1.0;               ///< preset: rest at each station
  double max_angle_deg = 20.0;        ///< preset: largest rotation from the home view
  double max_translation_m = 0.10;    ///< preset: largest translation from the home view
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< single_axis: the common axis, base frame
  std::vector<robot::JointWaypoint> waypoints;      ///< preset none; times default to the above
  std::vector<JointValuesSource> waypoint_sources;  ///< one per waypoint
};

/// The daemon's own settings (YAML section `daemon`, optional everywhere; every key is
/// documented in config/handeyed.yaml). Times in seconds, angles in degrees unless named.
struct DaemonSettings {
  // Output and command channels.
  std::string estimate_channel = "HANDEYE_ESTIMATE";
  std::string conditioning_channel = "HANDEYE_CONDITIONING";
  std::string status_channel = "HANDEYE_STATUS";
  std::string command_channel = "HANDEYE_COMMAND";
  /// Where calibration.json and the state file live (`--state-dir` overrides it).
  std::string state_dir = "/var/lib/handeyed";
  /// Heartbeat rate of status_t (also sent on every change), Hz.
  double status_rate_hz = 1.0;
  /// Stations between two writes of the state (it is also written on SIGTERM and on save).
  int save_every = 1;
  /// "error", "warning", "info" or "debug".
  std::string log_level = "info";
  // Station policy (pipeline::StationPolicy).
  double time_offset_s = 0.0;       ///< added to image stamps to put them on the robot clock
  double max_stamp_ahead_s = 5.0;  ///< messages stamped further ahead of the bus clock are refused
  double input_timeout_s = 2.0;    ///< an input this long silent while the other flows is said in status_t
  double still_window_s = 0.1;      ///< stillness is judged over t +- this
  double still_tolerance_rad = 2e-4;
  double settle_s = 0.3;            ///< still this long before a station is taken
  double min_rotation_deg = 2.0;    ///< moved at least this much since the last station ...
  double min_translation_m = 0.01;  ///< ... or this much
  int max_pending_frames = 64;     ///< frames waiting for the joints after them
  bool track_target = false;        ///< track the target's corners between full detections
  double target_still_px = 0.3;     ///< tracked target still below this RMS motion per frame
  int redetect_every_frames = 10;   ///< tracking lost: a full detection at most this often
  int track_window_px = 21;         ///< side of the tracker's Lucas-Kanade window
  int track_pyramid_levels = 3;     ///< the tracker's pyramid levels above the full image
  double track_min_points_fraction = 0.5;  ///< lost when fewer of the detected points survive
  int joint_state_queue = 500;      ///< receive queue of joint states (live bus), messages
  int image_queue = 30;             ///< receive queue of images (live bus), messages
  /// Where live images come from: "lcm" (image_t on camera.channel), "video:FILE" (a video
  /// file played at its frame rate; a relative FILE is resolved against the configuration's
  /// folder) or "v4l2:DEVICE" (a V4L2 capture device). Replays always take the log's images.
  std::string image_source = "lcm";
  double max_reprojection_px = 2.0; ///< target observations above this RMS are not used
  /// "target" (the scene's chessboard or AprilTag board), "targetless" (points tracked and
  /// the camera poses reconstructed up to scale) or "auto": targetless when the scene has no
  /// target.
  std::string mode = "auto";
  // Targetless.
  int points_max = 300;             ///< point tracks kept at most
  int points_min = 200;             ///< below this, new features are detected
  int points_window_px = 11;        ///< side of the point tracker's Lucas-Kanade window
  int points_coarse_window_px = 9;  ///< ... on the pyramid levels above the full image
  double points_min_corner_strength = 3.0;  ///< a new feature's structure-tensor floor, (grey / px)^2
  double points_max_parallax_px = 0.3;  ///< the point tracker's parallax check, pixels (0: off)
  double keyframe_rotation_deg = 4.0;    ///< a keyframe on the moving arm each time it turned this much ...
  double keyframe_translation_m = 0.03;  ///< ... or moved this much (both 0: none)
  int reconstruction_window = 10;   ///< newest keyframes the bundle adjustment moves per keyframe
  // Estimation.
  bool screening = true;            ///< station screening (consensus and test)
  bool estimate_noise = true;       ///< noise estimated from the residuals
  double max_rotation_sigma_deg = 1.0;      ///< converged only below these 1-sigma bounds
  double max_translation_sigma_rel = 0.02;  ///< fraction of the RMS camera-target distance
  int degraded_after = 3;           ///< newest stations disagreeing in a row: degraded
  bool auto_restart = false;        ///< on degraded, restart from the disagreeing stations
  int max_stations = 200;           ///< beyond this the oldest station is forgotten
  /// Targetless: converged needs this many stations used (pipeline::EstimatorPolicy); at most
  /// max_stations (by default it follows a smaller one down).
  int targetless_min_stations = 30;
  /// Live (the refinement on its worker thread): a refinement starts at most this often, s.
  double refinement_interval_s = 1.0;
  /// Live: the most of one core the refinement, and the targetless covariance update, may
  /// each take over time (daemon::CpuBudget); 1: no limit.
  double background_cpu_fraction = 0.1;
  double advice_max_angle_deg = 30.0;  ///< largest rotation the next-motion advice proposes
};

/// What a scenario file is read for: a synthetic world (`handeye synth`: `hand_eye` and
/// `trajectory` required) or a configuration of the daemon or of `handeye calibrate --log`
/// (both optional: the truth and the motion are not known there).
enum class ScenarioUse { kSynthesis, kConfiguration };

/// A synthetic world for `handeye synth` (documented in config/scenarios/README.md), or a
/// configuration with the same sections.
struct Scenario {
  std::string path;         ///< where it was read from
  std::string text;         ///< the file as read, echoed into truth.json
  uint64_t seed = 1;
  core::Setup setup = core::Setup::kEyeInHand;
  /// The true hand-eye transform: T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand).
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  RobotConfig robot;
  JointStreamConfig joint_states;
  CameraStreamConfig camera;
  SceneConfig scene;
  TrajectoryConfig trajectory;
  bool has_hand_eye = false;   ///< `hand_eye` was given (always for kSynthesis)
  bool has_trajectory = false; ///< `trajectory` was given (always for kSynthesis)
  DaemonSettings daemon;
};

/// Converts the trajectory's joint values to the chain's units (degrees to radians for the
/// revolute joints of `home_deg` / `q_deg` lists; prismatic joints are metres either way) and
/// checks them: one value per joint, inside the joint limits. Throws InputError listing every
/// problem with the file and line, naming the joint, value and limits.
void ResolveTrajectory(const robot::SerialChain& chain, Scenario* scenario);

/// Parses a scenario. Every problem (unknown or duplicated key, missing key, wrong type, bad
/// value) is reported with the file and line of the key; throws InputError listing all of
/// them, in line order. Relative file names (robot.urdf.file) are resolved against path's
/// folder. Joint values need ResolveTrajectory once the robot is built.
Scenario ParseScenario(const std::string& text, const std::string& path,
                       ScenarioUse use = ScenarioUse::kSynthesis);

/// Reads and parses the file at path; an unreadable file is an InputError naming it.
Scenario ReadScenarioFile(const std::string& path, ScenarioUse use = ScenarioUse::kSynthesis);

/// Reads an AprilTag board file: a YAML map with family (tag36h11), margin_m and tags (each
/// id, size_m, position_m, rpy_deg in the board frame), as an entry of a scenario's
/// scene.apriltag_boards without its pose. Throws InputError listing every problem with its
/// line.
vision::AprilTagBoard ReadAprilTagBoardFile(const std::string& path);

}  // namespace handeye::io
