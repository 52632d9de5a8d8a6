// `handeye calibrate`: the offline calibration from pose files, through the same estimator
// the daemon runs (gate, Kronecker accumulator, Table 1 classification, refinement).

#include <glob.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "commands.h"
#include "handeye/core/calibration.h"
#include "handeye/core/error.h"
#include "handeye/core/incremental_estimator.h"
#include "handeye/core/refinement.h"
#include "handeye/io/atomic_file.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/pose_file.h"
#include "handeye/io/scenario_file.h"
#include "handeye/robot/pose_interpolation.h"
#include "handeye/robot/time_offset.h"
#include "handeye/vision/peer_solvers.h"
#include "image_stations.h"
#include "log_stations.h"
#include "vision_module.h"

namespace handeye::app {

namespace {

struct CalibrateArgs {
  std::string base_T_ee;
  std::string ee_T_base;
  std::string cam_T_target;
  std::string target_T_cam;
  std::string robot_format = "auto";
  std::string camera_format = "auto";
  std::string log;
  std::string config;
  std::string images;      // --images: a glob pattern or a directory
  std::string intrinsics;  // with --images
  std::string target;      // with --images
  std::string match = "index";  // with --images: index or stamp
  std::string setup;  // empty: from --config with --log, else eye-in-hand
  std::string scale = "known";
  std::string mode = "auto";  // with --log: target, targetless, or auto (targetless without a target)
  std::string points = "tracked";  // targetless: tracked or target-corners
  std::string pairs = "all";
  double max_dt_s = 0.02;
  std::string time_offset = "0";  // seconds, or "auto"
  double time_offset_s = 0.0;     // the number, once parsed (or estimated)
  double still_window_s = 0.1;
  double still_tolerance_rad = 2e-4;
  std::string output;
  std::string save_stations;  // a directory for the stations as pose files
  std::string method = "refined";
  std::string truth;
  core::PoseNoise noise;
  std::string noise_model = "estimate";
  std::string screening = "on";
};

std::vector<io::StampedPose> ReadPoses(const std::string& path, const std::string& format,
                                       bool invert, std::vector<io::InputProblem>* problems) {
  try {
    io::PoseFileStats stats;
    std::vector<io::StampedPose> poses = io::ReadPoseFile(path, io::ParsePoseFormat(format), &stats);
    for (const std::string& w : stats.warnings) std::cerr << "handeye calibrate: warning: " << w << "\n";
    if (invert) {
      for (io::StampedPose& p : poses) p.T = p.T.inverse();
    }
    return poses;
  } catch (const io::InputError& e) {
    problems->insert(problems->end(), e.problems().begin(), e.problems().end());
  } catch (const std::invalid_argument& e) {
    problems->push_back({path, 0, e.what()});
  }
  return {};
}

std::string Fixed(double v, int digits) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(digits);
  os << v;
  return os.str();
}

std::string Vec3(const Eigen::Vector3d& v, int digits) {
  return "[" + Fixed(v.x(), digits) + ", " + Fixed(v.y(), digits) + ", " + Fixed(v.z(), digits) + "]";
}

void PrintSummary(const io::CalibrationReport& r, size_t stations, int64_t camera_dropped,
                  std::ostream& os) {
  const char* name = r.setup == core::Setup::kEyeInHand ? "T_ee_cam" : "T_base_cam";
  os << "handeye calibrate: " << (r.setup == core::Setup::kEyeInHand ? "eye-in-hand" : "eye-to-hand")
     << ", " << stations << " stations (" << camera_dropped << " camera samples dropped, "
     << r.stations_rejected.size() << " rejected by the screening), " << r.motions_used
     << " motion pairs used\n";
  os << "  motions:     " << core::ToString(r.observability.motion_case) << ": " << r.message << "\n";
  os << "  status:      " << core::ToString(r.status) << " (method " << r.method << ")\n";
  if (r.status == core::HandEyeSolution::Status::kInsufficient) return;
  const Eigen::Quaterniond q(r.X.linear());
  const Eigen::Vector4d xyzw = q.w() < 0 ? Eigen::Vector4d(-q.x(), -q.y(), -q.z(), -q.w())
                                         : Eigen::Vector4d(q.x(), q.y(), q.z(), q.w());
  os << "  " << name << " translation [m]:  " << Vec3(r.X.translation(), 6) << "\n";
  os << "  " << name << " quaternion xyzw:  [" << Fixed(xyzw(0), 6) << ", " << Fixed(xyzw(1), 6)
     << ", " << Fixed(xyzw(2), 6) << ", " << Fixed(xyzw(3), 6) << "]\n";
  if (r.observability.translation == core::TranslationObservability::kLine) {
    os << "  translation known up to t + alpha * " << Vec3(r.observability.free_axis, 4)
       << " (free axis); shown: the component orthogonal to it\n";
  } else if (r.observability.translation == core::TranslationObservability::kNone) {
    os << "  translation not determined by these motions\n";
  }
  if (r.scale) {
    os << "  scale [m per camera unit]: " << *r.scale;
    if (r.scale_stddev) os << " (1-sigma " << *r.scale_stddev << ")";
    os << "\n";
  }
  const double sigma_rot = std::sqrt(std::max(0.0, r.covariance.topLeftCorner<3, 3>().trace()));
  const double sigma_t = std::sqrt(std::max(0.0, r.covariance.bottomRightCorner<3, 3>().trace()));
  os << "  1-sigma:     rotation " << Fixed(sigma_rot * 180.0 / M_PI, 4) << " deg, translation "
     << Fixed(sigma_t * 1000.0, 3) << " mm\n";
  os << "  residuals:   rotation " << Fixed(r.residuals.rotation_deg_rms, 4)
     << " deg rms, translation " << Fixed(r.residuals.translation_m_rms * 1000.0, 3)
     << " mm rms (AX vs XB over pairs)\n";
}

// Stations from two pose files, associated by time.
// With `offset`, the camera-to-robot clock offset is estimated from the streams first.
std::vector<core::Station> StationsFromPoseFiles(const CalibrateArgs& args, core::Setup setup,
                                                 std::vector<io::InputProblem>* problems,
                                                 int64_t* dropped,
                                                 robot::TimeOffsetEstimate* offset) {
  const bool robot_inverse = args.base_T_ee.empty();
  const bool camera_inverse = args.cam_T_target.empty();
  const std::string& robot_path = robot_inverse ? args.ee_T_base : args.base_T_ee;
  const std::string& camera_path = camera_inverse ? args.target_T_cam : args.cam_T_target;
  const std::vector<io::StampedPose> robot_poses =
      ReadPoses(robot_path, args.robot_format, robot_inverse, problems);
  const std::vector<io::StampedPose> camera_poses =
      ReadPoses(camera_path, args.camera_format, camera_inverse, problems);
  if (!problems->empty()) return {};
  std::vector<robot::RobotSample> robot_samples;
  for (const io::StampedPose& p : robot_poses) robot_samples.push_back({p.utime, p.T});
  std::vector<robot::CameraSample> camera_samples;
  for (const io::StampedPose& p : camera_poses) camera_samples.push_back({p.utime, p.T});
  robot::AssociationOptions assoc;
  assoc.max_dt_us = std::llround(args.max_dt_s * 1e6);
  assoc.time_offset_us = std::llround(args.time_offset_s * 1e6);
  if (offset) {
    robot::TimeOffsetOptions oo;
    oo.max_dt_us = assoc.max_dt_us;
    oo.Validate();
    *offset = robot::EstimateTimeOffset(robot_samples, camera_samples, setup, oo);
    if (!offset->usable()) {
      throw Error(ErrorKind::kBadOption, "--time-offset auto: " + robot_path + " and " +
                                             camera_path + ": " + offset->message);
    }
    assoc.time_offset_us = offset->offset_us();
    std::cerr << "handeye calibrate: camera-to-robot time offset " << Fixed(offset->seconds * 1e3, 3)
              << " ms (1-sigma " << Fixed(offset->std_seconds * 1e3, 3) << " ms) from "
              << offset->stations << " samples and " << offset->pairs << " motion pairs\n";
  }
  robot::AssociationResult matched = robot::AssociateByTime(robot_samples, camera_samples, assoc);
  if (matched.stations.size() < 3) {
    std::ostringstream os;
    os << "too few stations from " << robot_path << " and " << camera_path << ": "
       << matched.stations.size() << " of " << camera_samples.size()
       << " camera samples matched a robot pose (need at least 3; dropped "
       << matched.dropped_before_first << " before the first robot sample, "
       << matched.dropped_after_last << " after the last, " << matched.dropped_gap
       << " in robot gaps longer than --max-dt)";
    throw Error(ErrorKind::kBadOption, os.str());
  }
  *dropped = matched.dropped();
  return std::move(matched.stations);
}

// Stations from an LCM log: joint states through the configured robot, chessboard detections
// in the images taken while the arm was still.
std::vector<core::Station> StationsFromLogFile(const CalibrateArgs& args, const io::Scenario& config,
                                               bool targetless, int64_t* dropped,
                                               std::vector<core::CameraPoseCovariance>* correlated) {
  LogStationOptions lo;
  lo.targetless = targetless;
  if (args.points == "target-corners") lo.points = LogStationOptions::Points::kTargetCorners;
  lo.time_offset_us = std::llround(args.time_offset_s * 1e6);
  lo.max_gap_us = std::max<int64_t>(1, std::llround(args.max_dt_s * 1e6));
  lo.still_window_us = std::llround(args.still_window_s * 1e6);
  lo.still_tolerance_rad = args.still_tolerance_rad;
  try {
    lo.Validate();
  } catch (const std::invalid_argument& e) {
    throw Error(ErrorKind::kBadOption,
                std::string("--still-window / --still-tolerance: ") + e.what());
  }
  LogStations found = LoadVisionModule("calibrate --log").stations_from_log(args.log, config, lo);
  *correlated = std::move(found.covariances);
  for (const std::string& w : found.warnings) std::cerr << "handeye calibrate: warning: " << w << "\n";
  std::cerr << "handeye calibrate: " << args.log << ": " << found.joint_states << " joint states ("
            << found.joint_states_rejected << " rejected), " << found.images << " images ("
            << found.undecodable << " messages undecodable, " << found.images_out_of_order
            << " more skipped for their stamps, " << found.images_corrupt
            << " with corrupt pixels, " << found.log_defects
            << " log defects), " << found.still_periods << " still periods ("
            << found.unknown_stillness << " images without joint states around them), "
            << found.stations.size() << " stations ("
            << (targetless ? "keyframes not posed: " : "target not found in ") << found.target_not_found
            << (found.keyframes_moved > 0
                    ? ", " + std::to_string(found.keyframes_moved) + " taken from the next image after an unusable one"
                    : std::string())
            << ")\n";
  if (targetless) {
    std::cerr << "handeye calibrate: targetless: " << found.segments << " segment(s) of unknown scale";
    for (size_t k = 0; k < found.segment_reasons.size(); ++k) {
      std::cerr << (k == 0 ? ": " : "; ") << "segment " << k << " from " << found.segment_reasons[k];
    }
    std::cerr << "; tracks at the keyframes:";
    for (int n : found.keyframe_tracks) std::cerr << " " << n;
    std::cerr << "; median " << Fixed(found.median_track_survival_percent, 0)
              << " % of a keyframe's tracks reach the next\n";
  }
  if (found.stations.size() < 3) {
    throw Error(ErrorKind::kBadOption, "too few stations from " + args.log + ": " +
                                           std::to_string(found.stations.size()) +
                                           " (need at least 3)");
  }
  *dropped = found.target_not_found;
  return found.stations;
}

// Whether the file name ends in an image extension OpenCV reads (any case).
bool IsImageFileName(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const char* known : {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm"}) {
    if (ext == known) return true;
  }
  return false;
}

// The image files of --images: a directory (its files with an image extension, so that a
// README or the intrinsics beside them do not count) or a glob pattern (every match), sorted
// by name.
std::vector<std::string> ImageFiles(const std::string& pattern) {
  std::vector<std::string> files;
  std::error_code error;
  if (std::filesystem::is_directory(pattern, error)) {
    for (const auto& entry : std::filesystem::directory_iterator(pattern, error)) {
      if (entry.is_regular_file() && IsImageFileName(entry.path())) {
        files.push_back(entry.path().string());
      }
    }
  } else {
    glob_t found{};
    if (::glob(pattern.c_str(), 0, nullptr, &found) == 0) {
      for (size_t i = 0; i < found.gl_pathc; ++i) files.emplace_back(found.gl_pathv[i]);
    }
    ::globfree(&found);
  }
  std::sort(files.begin(), files.end());
  return files;
}

// The stamp in an image's file name: its first number, seconds (1700000000.123456.png).
std::optional<int64_t> StampOfFileName(const std::string& path) {
  const std::string name = std::filesystem::path(path).filename().string();
  const size_t begin = name.find_first_of("0123456789");
  if (begin == std::string::npos) return std::nullopt;
  size_t end = begin;
  while (end < name.size() && (std::isdigit(static_cast<unsigned char>(name[end])) ||
                               (name[end] == '.' && end + 1 < name.size() &&
                                std::isdigit(static_cast<unsigned char>(name[end + 1]))))) {
    ++end;
  }
  return std::llround(std::stod(name.substr(begin, end - begin)) * 1e6);
}

// Stations from a folder of images and robot poses: the target detected in each image with
// the intrinsics, matched to the robot poses by index (the k-th image with the k-th pose) or
// by the stamp in the file name (interpolated as pose files are).
std::vector<core::Station> StationsFromImages(const CalibrateArgs& args,
                                              std::vector<io::InputProblem>* problems,
                                              int64_t* dropped) {
  const bool robot_inverse = args.base_T_ee.empty();
  const std::string& robot_path = robot_inverse ? args.ee_T_base : args.base_T_ee;
  const std::vector<io::StampedPose> robot_poses =
      ReadPoses(robot_path, args.robot_format, robot_inverse, problems);
  const std::vector<std::string> files = ImageFiles(args.images);
  if (files.empty()) problems->push_back({args.images, 0, "no image file matches"});
  std::vector<int64_t> stamps;
  if (args.match == "stamp") {
    for (const std::string& f : files) {
      const std::optional<int64_t> stamp = StampOfFileName(f);
      if (!stamp) problems->push_back({f, 0, "--match stamp: no number (seconds) in the file name"});
      stamps.push_back(stamp.value_or(0));
    }
  } else if (problems->empty() && files.size() != robot_poses.size()) {
    problems->push_back({args.images, 0, std::to_string(files.size()) + " images, but " +
                                             robot_path + " holds " +
                                             std::to_string(robot_poses.size()) +
                                             " robot poses: --match index pairs them one to one"});
  }
  if (!problems->empty()) return {};
  const std::vector<ImageDetection> detections =
      LoadVisionModule("calibrate --images").detect_in_images(files, args.intrinsics, args.target);
  std::vector<robot::CameraSample> camera_samples;
  std::vector<core::Station> stations;
  int64_t without_target = 0;
  for (size_t i = 0; i < detections.size(); ++i) {
    const ImageDetection& d = detections[i];
    if (!d.found) {
      std::cerr << "handeye calibrate: " << d.path << ": no usable target: " << d.reason << "\n";
      ++without_target;
      continue;
    }
    if (args.match == "stamp") {
      camera_samples.push_back({stamps[i], d.T_cam_target});
    } else {
      stations.push_back({robot_poses[i].utime, robot_poses[i].T, d.T_cam_target, 0});
    }
  }
  if (args.match == "stamp") {
    std::vector<robot::RobotSample> robot_samples;
    for (const io::StampedPose& p : robot_poses) robot_samples.push_back({p.utime, p.T});
    robot::AssociationOptions assoc;
    assoc.max_dt_us = std::llround(args.max_dt_s * 1e6);
    assoc.time_offset_us = std::llround(args.time_offset_s * 1e6);
    robot::AssociationResult matched = robot::AssociateByTime(robot_samples, camera_samples, assoc);
    *dropped += matched.dropped();
    stations = std::move(matched.stations);
  }
  std::cerr << "handeye calibrate: " << args.images << ": " << detections.size() << " images, "
            << without_target << " without a usable target, " << stations.size()
            << " stations\n";
  if (stations.size() < 3) {
    throw Error(ErrorKind::kBadOption, "too few stations from " + args.images + " and " +
                                           robot_path + ": " + std::to_string(stations.size()) +
                                           " (need at least 3)");
  }
  *dropped += without_target;
  return stations;
}

// What the options ask for, once checked, and the configuration they name.
struct CalibratePlan {
  bool from_log = false;     // --log
  bool from_images = false;  // --images (with robot poses); else pose files
  std::optional<io::Scenario> config;
  core::Setup setup = core::Setup::kEyeInHand;
  bool known_scale = true;
  bool targetless = false;  // --log without a target model: reconstruction up to scale
  core::PairPolicy pairs = core::PairPolicy::kAll;
  std::optional<vision::PeerMethod> peer;  // a reference method instead of ours
  bool auto_offset = false;                // --time-offset auto
};

// Where the stations come from: a log, a folder of images with robot poses, or robot and
// camera pose files; refuses any other combination. Sets the plan's from_log / from_images.
void PlanSource(const CalibrateArgs& args, CalibratePlan* plan) {
  const bool from_log = !args.log.empty();
  const bool from_images = !args.images.empty();
  const bool robot_files = !args.base_T_ee.empty() || !args.ee_T_base.empty();
  const bool camera_files = !args.cam_T_target.empty() || !args.target_T_cam.empty();
  if (int{from_log} + int{from_images} + int{camera_files} != 1 || (from_log && robot_files)) {
    throw Error(ErrorKind::kBadOption,
                "give either --log with --config, or --images with robot poses, or robot and "
                "camera pose files");
  }
  if (from_log && args.config.empty()) {
    throw Error(ErrorKind::kBadOption,
                "--log needs --config (robot, camera and target, e.g. the scenario file)");
  }
  if (!from_images && (!args.intrinsics.empty() || !args.target.empty())) {
    throw Error(ErrorKind::kBadOption, "--intrinsics and --target go with --images");
  }
  if (from_images) {
    if (args.intrinsics.empty() || args.target.empty()) {
      throw Error(ErrorKind::kBadOption,
                  "--images needs --intrinsics (ViSP camera XML or OpenCV YAML) and --target "
                  "(e.g. chessboard:9x6:0.03)");
    }
    if (args.match != "index" && args.match != "stamp") {
      throw Error(ErrorKind::kBadOption, "--match must be index or stamp, got '" + args.match + "'");
    }
    try {
      ParseTargetSpec(args.target);
    } catch (const std::invalid_argument& e) {
      throw Error(ErrorKind::kBadOption, e.what());
    }
  }
  if ((from_images || camera_files) && args.base_T_ee.empty() == args.ee_T_base.empty()) {
    throw Error(ErrorKind::kBadOption, "give exactly one of --base-T-ee and --ee-T-base");
  }
  if (camera_files && args.cam_T_target.empty() == args.target_T_cam.empty()) {
    throw Error(ErrorKind::kBadOption, "give exactly one of --cam-T-target and --target-T-cam");
  }
  plan->from_log = from_log;
  plan->from_images = from_images;
}

// --setup, else the configuration's, else eye-in-hand; a --setup the configuration
// contradicts is refused.
core::Setup ResolveSetup(const CalibrateArgs& args, const std::optional<io::Scenario>& config) {
  core::Setup setup = config ? config->setup : core::Setup::kEyeInHand;
  if (args.setup == "eye-to-hand") {
    setup = core::Setup::kEyeToHand;
  } else if (args.setup == "eye-in-hand") {
    setup = core::Setup::kEyeInHand;
  } else if (!args.setup.empty()) {
    throw Error(ErrorKind::kBadOption,
                "--setup must be eye-in-hand or eye-to-hand, got '" + args.setup + "'");
  }
  if (config && setup != config->setup) {
    // The wrong setup fits nothing; say so instead of solving the wrong equations.
    throw Error(ErrorKind::kBadOption,
                "--setup " + args.setup + " contradicts " + args.config + ", which says " +
                    (config->setup == core::Setup::kEyeInHand ? "eye-in-hand" : "eye-to-hand"));
  }
  return setup;
}

// The reference method --method names, or none for ours (refined, two-step, joint).
std::optional<vision::PeerMethod> ReferenceMethod(const CalibrateArgs& args, bool known_scale) {
  if (args.method == "refined" || args.method == "two-step" || args.method == "joint") {
    return std::nullopt;
  }
  vision::PeerMethod peer;
  try {
    peer = vision::ParsePeerMethod(args.method);
  } catch (const std::invalid_argument& e) {
    throw Error(ErrorKind::kBadOption,
                std::string("--method: ") + e.what() + " (or refined, two-step, joint)");
  }
  if (!known_scale) {
    throw Error(ErrorKind::kBadOption,
                "--method " + args.method +
                    " needs metric camera poses; with --scale unknown use refined, two-step "
                    "or joint");
  }
  return peer;
}

// Whether --time-offset is auto; otherwise sets args->time_offset_s to its seconds.
bool ParseTimeOffset(bool from_stills, CalibrateArgs* args) {
  const bool auto_offset = args->time_offset == "auto";
  if (auto_offset && from_stills) {
    throw Error(ErrorKind::kBadOption,
                "--time-offset auto needs continuous pose streams (pose files); with --log or "
                "--images give the offset in seconds");
  }
  if (!auto_offset) {
    char* end = nullptr;
    args->time_offset_s = std::strtod(args->time_offset.c_str(), &end);
    if (args->time_offset.empty() || *end != '\0' || !(std::abs(args->time_offset_s) <= 3600.0)) {
      throw Error(ErrorKind::kBadOption,
                  "--time-offset must be auto or a number of seconds within +-3600, got '" +
                      args->time_offset + "'");
    }
  }
  return auto_offset;
}

// Checks every option, in the order of the command line's help, and reads --config.
CalibratePlan PlanCalibration(CalibrateArgs* args) {
  CalibratePlan plan;
  PlanSource(*args, &plan);
  // A configuration: a scenario file or handeyed's, whose hand_eye and trajectory are optional.
  if (!args->config.empty()) {
    plan.config = io::ReadScenarioFile(args->config, io::ScenarioUse::kConfiguration);
  }
  plan.setup = ResolveSetup(*args, plan.config);
  if (args->scale != "known" && args->scale != "unknown") {
    throw Error(ErrorKind::kBadOption,
                "--scale must be known or unknown, got '" + args->scale + "'");
  }
  plan.known_scale = args->scale == "known";
  if (args->mode != "auto" && args->mode != "target" && args->mode != "targetless") {
    throw Error(ErrorKind::kBadOption, "--mode must be auto, target or targetless, got '" + args->mode + "'");
  }
  if (args->mode != "auto" && !plan.from_log) throw Error(ErrorKind::kBadOption, "--mode needs --log");
  if (args->points != "tracked" && args->points != "target-corners") {
    throw Error(ErrorKind::kBadOption, "--points must be tracked or target-corners, got '" + args->points + "'");
  }
  if (plan.from_log) {
    const bool has_target =
        !plan.config->scene.chessboards.empty() || !plan.config->scene.apriltag_boards.empty();
    plan.targetless = args->mode == "targetless" || (args->mode == "auto" && !has_target);
    // The reconstruction knows camera translations up to one scale per segment.
    if (plan.targetless) plan.known_scale = false;
    if (args->points != "tracked" && !plan.targetless) {
      throw Error(ErrorKind::kBadOption, "--points " + args->points + " needs the targetless mode (--mode targetless)");
    }
    if (plan.targetless && plan.setup == core::Setup::kEyeToHand) {
      throw Error(ErrorKind::kBadOption,
                  "the targetless mode reconstructs the scene a moving camera sees: eye-in-hand "
                  "only (eye-to-hand needs a target on the flange, --mode target)");
    }
  }
  if (args->pairs != "all" && args->pairs != "consecutive") {
    throw Error(ErrorKind::kBadOption,
                "--pairs must be all or consecutive, got '" + args->pairs + "'");
  }
  plan.pairs = args->pairs == "all" ? core::PairPolicy::kAll : core::PairPolicy::kConsecutive;
  plan.peer = ReferenceMethod(*args, plan.known_scale);
  if (!(args->max_dt_s >= 0.0 && args->max_dt_s <= 3600.0)) {
    throw Error(ErrorKind::kBadOption, "--max-dt must be a number of seconds in [0, 3600]");
  }
  if (args->noise_model != "estimate" && args->noise_model != "fixed") {
    throw Error(ErrorKind::kBadOption,
                "--noise-model must be estimate or fixed, got '" + args->noise_model + "'");
  }
  if (args->screening != "on" && args->screening != "off") {
    throw Error(ErrorKind::kBadOption,
                "--screening must be on or off, got '" + args->screening + "'");
  }
  plan.auto_offset = ParseTimeOffset(plan.from_log || plan.from_images, args);
  return plan;
}

// The stations, the clock offset when estimated and the truth to compare with.
struct CalibrationInputs {
  std::vector<core::Station> stations;
  int64_t dropped = 0;  // camera samples without a robot pose, or images without the target
  std::optional<robot::TimeOffsetEstimate> offset;  // with --time-offset auto
  std::optional<Eigen::Isometry3d> truth;           // with --truth
  // Targetless: the reconstruction's joint covariances of the camera poses.
  std::vector<core::CameraPoseCovariance> correlated;
};

// Reads the inputs; throws io::InputError listing every problem of all files at once.
CalibrationInputs ReadInputs(const CalibrateArgs& args, const CalibratePlan& plan) {
  std::vector<io::InputProblem> problems;
  CalibrationInputs inputs;
  if (plan.auto_offset) inputs.offset.emplace();
  if (plan.from_log) {
    inputs.stations = StationsFromLogFile(args, *plan.config, plan.targetless, &inputs.dropped, &inputs.correlated);
  } else if (plan.from_images) {
    inputs.stations = StationsFromImages(args, &problems, &inputs.dropped);
  } else {
    inputs.stations = StationsFromPoseFiles(args, plan.setup, &problems, &inputs.dropped,
                                            inputs.offset ? &*inputs.offset : nullptr);
  }
  if (!args.truth.empty()) {
    try {
      inputs.truth = io::ParseCalibrationJson(io::ReadTextFile(args.truth), args.truth).X;
    } catch (const io::InputError& e) {
      problems.insert(problems.end(), e.problems().begin(), e.problems().end());
    }
  }
  if (!problems.empty()) throw io::InputError(problems);
  return inputs;
}

// Screening, linear solution, refinement and the status test, as the options ask.
core::CalibrationOptions CalibrationOptionsOf(const CalibrateArgs& args,
                                              const CalibratePlan& plan) {
  core::CalibrationOptions co;
  co.solver.known_scale = plan.known_scale;
  co.pairs = plan.pairs;
  co.method = args.method == "two-step" || plan.peer ? core::CalibrationMethod::kTwoStep
              : args.method == "joint"               ? core::CalibrationMethod::kJoint
                                                     : core::CalibrationMethod::kRefined;
  co.refinement.noise = args.noise;
  co.refinement.estimate_noise = args.noise_model == "estimate";
  co.screening.enabled = args.screening == "on";
  co.reconstructed_camera_poses = plan.targetless;
  return co;
}

// The estimate reported: ours, or a reference method's.
struct Estimate {
  core::HandEyeSolution solution;
  std::string method;
};

// The reference method on the stations the screening kept, judged on their pairs; nothing
// (the reason on stderr) when it fails.
std::optional<Estimate> ReferenceEstimate(const CalibrateArgs& args, vision::PeerMethod peer,
                                          core::Setup setup,
                                          const std::vector<core::Station>& stations,
                                          const core::Calibration& cal,
                                          const core::SolverOptions& solver) {
  std::vector<core::Station> used;
  for (int i : cal.used) used.push_back(stations[static_cast<size_t>(i)]);
  const vision::PeerResult pr =
      LoadVisionModule("--method " + args.method).solve_with_peer(peer, setup, used);
  if (!pr.ok) {
    std::cerr << "handeye calibrate: " << args.method << " failed: " << pr.message << "\n";
    return std::nullopt;
  }
  core::EstimatorOptions eo;
  eo.solver = solver;
  eo.gate_enabled = false;
  core::IncrementalEstimator estimator(eo);
  for (const core::Station& st : used) estimator.AddStation(st, setup);
  Estimate estimate{cal.solution, std::string(vision::ToString(peer)) +
                                      (peer == vision::PeerMethod::kVisp ? " (ViSP)"
                                                                         : " (OpenCV)")};
  estimate.solution.X = pr.X;
  core::UpdateDiagnostics(estimator.accumulator(), eo.solver, &estimate.solution);
  return estimate;
}

void PrintRejectedStations(const std::vector<core::RejectedStation>& rejected) {
  for (const core::RejectedStation& r : rejected) {
    std::cerr << "handeye calibrate: station " << r.index << " (t = "
              << Fixed(static_cast<double>(r.utime) * 1e-6, 6) << " s) rejected: " << r.reason
              << "\n";
  }
}

io::CalibrationReport MakeReport(const CalibrateArgs& args, const CalibratePlan& plan,
                                 const CalibrationInputs& inputs,
                                 const core::CalibrationOptions& options,
                                 const core::Calibration& cal, const Estimate& estimate) {
  io::CalibrationReport report = io::MakeCalibrationReport(
      cal, estimate.solution, estimate.method, plan.setup, plan.known_scale,
      static_cast<int64_t>(inputs.stations.size()), options.refinement.estimate_noise);
  report.time_offset_s = inputs.offset ? inputs.offset->seconds : args.time_offset_s;
  if (inputs.offset) {
    report.time_offset_std_s = inputs.offset->std_seconds;
    report.time_offset_estimated = true;
  }
  return report;
}

void PrintTruthError(const io::CalibrationReport& report, const Eigen::Isometry3d& truth,
                     const std::string& truth_path, std::ostream& os) {
  const double rot_err = core::RotationAngle(truth.linear().transpose() * report.X.linear());
  const double trans_err = (truth.translation() - report.X.translation()).norm();
  os << "  vs truth:    rotation error " << Fixed(rot_err * 180.0 / M_PI, 4)
     << " deg, translation error " << Fixed(trans_err * 1000.0, 3) << " mm (" << truth_path
     << ")\n";
  if (report.observability.translation == core::TranslationObservability::kLine) {
    // Only t_perp is determined; its error is what the estimate can be judged by.
    const Eigen::Vector3d n = report.observability.free_axis;
    const Eigen::Vector3d d = truth.translation() - report.X.translation();
    os << "  vs truth:    translation error orthogonal to the free axis "
       << Fixed((d - n.dot(d) * n).norm() * 1000.0, 3) << " mm\n";
  }
}

// The stations as TUM pose files in `dir` (base_T_ee.tum, cam_T_target.tum; T_ee_base and
// T_target_cam are not written: the files hold the solver's convention), which `handeye
// calibrate --base-T-ee ... --cam-T-target ...` reads back: the keyframes of a log or of
// images, and in the targetless mode the reconstruction's camera poses (in its unit).
void SaveStations(const std::string& dir, const std::vector<core::Station>& stations, bool known_scale) {
  std::vector<io::StampedPose> robot, camera;
  for (const core::Station& s : stations) {
    robot.push_back({s.utime, s.T_base_ee});
    camera.push_back({s.utime, s.T_cam_ref});
  }
  io::CreateDirectories(dir);
  io::WriteFileAtomically(dir + "/base_T_ee.tum", io::FormatTum(robot, "T_base_ee of the stations, metres"));
  io::WriteFileAtomically(dir + "/cam_T_target.tum",
                          io::FormatTum(camera, known_scale ? "T_cam_target of the stations, metres"
                                                            : "T_cam_ref of the stations, up to scale"));
}

int RunCalibrate(CalibrateArgs args) {
  const CalibratePlan plan = PlanCalibration(&args);
  const CalibrationInputs inputs = ReadInputs(args, plan);
  if (!args.save_stations.empty()) SaveStations(args.save_stations, inputs.stations, plan.known_scale);
  const core::CalibrationOptions options = CalibrationOptionsOf(args, plan);
  const core::Calibration cal = core::CalibrateStations(inputs.stations, plan.setup, options, inputs.correlated);
  Estimate estimate{cal.solution, cal.method};
  if (plan.peer) {
    const std::optional<Estimate> reference =
        ReferenceEstimate(args, *plan.peer, plan.setup, inputs.stations, cal, options.solver);
    if (!reference) return kExitInternal;
    estimate = *reference;
  }
  PrintRejectedStations(cal.rejected);
  const io::CalibrationReport report = MakeReport(args, plan, inputs, options, cal, estimate);
  if (!args.output.empty()) io::WriteFileAtomically(args.output, io::ToJson(report));
  PrintSummary(report, inputs.stations.size(), inputs.dropped, std::cout);
  if (inputs.truth) PrintTruthError(report, *inputs.truth, args.truth, std::cout);
  return estimate.solution.status == core::HandEyeSolution::Status::kFull ? kExitFull
                                                                          : kExitPartial;
}

}  // namespace

void AddCalibrateCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<CalibrateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate",
      "Hand-eye calibration from robot poses and camera poses (files). Exit status: 0 full, "
      "3 partial (the JSON says what is observable), 2 bad input, 1 internal error.");
  cmd->add_option("--base-T-ee", args->base_T_ee, "flange poses in the robot base (T_base_ee)");
  cmd->add_option("--ee-T-base", args->ee_T_base, "the inverse: base in the flange (T_ee_base)");
  cmd->add_option("--cam-T-target", args->cam_T_target,
                  "target (or SfM world) poses in the camera (T_cam_target)");
  cmd->add_option("--target-T-cam", args->target_T_cam,
                  "the inverse: camera poses in the target or SfM world (T_target_cam)");
  cmd->add_option("--log", args->log,
                  "instead of pose files: an LCM log of joint_state_t and image_t (e.g. from "
                  "`handeye synth`); stations are the still periods with the target found");
  cmd->add_option("--mode", args->mode,
                  "with --log: target (detect the configuration's target), targetless (track points "
                  "and reconstruct up to scale; implies --scale unknown) or auto: targetless when the "
                  "configuration's scene has no target")
      ->capture_default_str();
  cmd->add_option("--points", args->points,
                  "targetless: tracked (points tracked through every image) or target-corners (the "
                  "configuration's target detected in the still periods, its corners reconstructed "
                  "without its model, as the seed paper's Experiment 1)")
      ->capture_default_str();
  cmd->add_option("--images", args->images,
                  "instead of camera pose files: a folder (its image files) or a glob pattern of "
                  "images, sorted by name, with robot poses from --base-T-ee or --ee-T-base; the "
                  "target found in each gives the camera pose");
  cmd->add_option("--intrinsics", args->intrinsics,
                  "with --images: the camera, a ViSP camera XML or an OpenCV calibration YAML");
  cmd->add_option("--target", args->target,
                  "with --images: chessboard:COLSxROWS:SQUARE_M (inner corners, metres), "
                  "apriltag:36h11:SIZE_M[:ID] (one tag) or apriltag-board:FILE (a YAML board: "
                  "family, margin_m, tags with id, size_m, position_m, rpy_deg)");
  cmd->add_option("--match", args->match,
                  "with --images: index (the k-th image with the k-th robot pose) or stamp (the "
                  "first number in the file name, seconds, on the robot clock plus --time-offset)")
      ->capture_default_str();
  cmd->add_option("--still-window", args->still_window_s,
                  "with --log: seconds before and after an image over which the joints must not "
                  "move for the arm to count as still")
      ->capture_default_str();
  cmd->add_option("--still-tolerance", args->still_tolerance_rad,
                  "with --log: largest joint change (rad or m) within the window that still "
                  "counts as still; above the encoder noise")
      ->capture_default_str();
  cmd->add_option("--config", args->config,
                  "with --log: YAML with the robot, camera, chessboard and channels (a scenario "
                  "file of `handeye synth` has these sections)");
  cmd->add_option("--robot-format", args->robot_format,
                  "auto, tum, csv or visp-yaml (a printf pattern such as pose_fPe_%d.yaml)")
      ->capture_default_str();
  cmd->add_option("--camera-format", args->camera_format, "auto, tum, csv or visp-yaml")
      ->capture_default_str();
  cmd->add_option("--setup", args->setup,
                  "eye-in-hand or eye-to-hand (default: the --config's, else eye-in-hand)");
  cmd->add_option("--scale", args->scale,
                  "known, or unknown: camera translations known up to one scale (SfM)")
      ->capture_default_str();
  cmd->add_option("--pairs", args->pairs, "all or consecutive station pairs")->capture_default_str();
  cmd->add_option("--max-dt", args->max_dt_s,
                  "seconds: a camera sample farther than this from the robot samples on either "
                  "side is dropped")
      ->capture_default_str();
  cmd->add_option("--time-offset", args->time_offset,
                  "seconds added to camera stamps, or auto: estimated from continuous pose "
                  "streams (searched within +-0.5 s)")
      ->capture_default_str();
  cmd->add_option("--output", args->output, "write the result as JSON to this file (atomically)");
  cmd->add_option("--save-stations", args->save_stations,
                  "write the stations to this directory as base_T_ee.tum and cam_T_target.tum "
                  "(the keyframes of --log or --images; targetless: the reconstruction's poses)");
  cmd->add_option("--method", args->method,
                  "refined, two-step, joint, or a reference method: tsai, park, horaud, "
                  "andreff, daniilidis (OpenCV), visp")
      ->capture_default_str();
  cmd->add_option("--truth", args->truth,
                  "a ground-truth JSON (as `handeye generate` writes): print the error against it");
  cmd->add_option("--robot-rot-noise", args->noise.robot_rot_rad,
                  "refinement noise model: robot rotation, rad (1 sigma)")
      ->capture_default_str();
  cmd->add_option("--robot-trans-noise", args->noise.robot_trans_m,
                  "refinement noise model: robot translation, m")
      ->capture_default_str();
  cmd->add_option("--camera-rot-noise", args->noise.camera_rot_rad,
                  "refinement noise model: camera rotation, rad")
      ->capture_default_str();
  cmd->add_option("--camera-trans-noise", args->noise.camera_trans_m,
                  "refinement noise model: camera translation, m")
      ->capture_default_str();
  cmd->add_option("--noise-model", args->noise_model,
                  "estimate: the four noise levels above are a prior, the levels come from the "
                  "residuals; fixed: use them as given")
      ->capture_default_str();
  cmd->add_option("--screening", args->screening,
                  "on: stations that disagree with the consensus and fail the chi-square test "
                  "are left out and listed; off: every station is used")
      ->capture_default_str();
  SetCommandRun(cmd, exit_code, [args]() { return RunCalibrate(*args); });
}

}  // namespace handeye::app
