// End-to-end tests of `handeye synth`: the log decodes with the expected counts and order,
// rendered corners are where the true poses predict, the targetless scene has corners to
// track, the output is deterministic, bad scenarios are named, and `handeye calibrate --log`
// recovers X from a log or says what Table 1 says the motions cannot determine.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "handeye/core/lie.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/lcm_log.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/io/pose_file.h"
#include "handeye/vision/camera_model.h"
#include "handeye/vision/image_codec.h"
#include "handeye/vision/scene.h"
#include "support/run_handeye.h"
#include "support/synth_log.h"
#include "support/temp_dir.h"

namespace handeye::app {
namespace {

using Catch::Matchers::Contains;
using Json = nlohmann::json;
using test::TempDir;

// The required median error of the corners found by OpenCV against the true projection (JPEG,
// noise, blur and distortion included).
constexpr double kCornerMedianTolPx = 0.3;
// Corners goodFeaturesToTrack must find in the targetless scene for KLT to have enough tracks.
constexpr int kMinTrackableCorners = 150;
// Calibration from a 640x480 log of 8 stations: the refined result is typically a few
// hundredths of a degree and a few tenths of a millimetre off; the bounds leave a margin of ~5.
constexpr double kLogCalibRotTolDeg = 0.1;
constexpr double kLogCalibTransTolM = 0.003;

test::RunResult Handeye(const std::string& args) { return test::Run(HANDEYE_BINARY, args); }

// A motion preset, and the exit code and motion case `calibrate` must report for it.
struct Table1Case {
  const char* preset;
  int exit_code;
  const char* motion_case;
};

// A UR5e eye-in-hand world small enough for a unit test; `preset`, `stations`, the frame rate
// and the format vary.
std::string Scenario(const std::string& preset, int stations, double fps,
                     const std::string& format = "mjpeg", const std::string& extra = "") {
  return R"(seed: 4
setup: eye-in-hand
hand_eye: {translation_m: [0.035, -0.062, 0.048], rpy_deg: [1.5, -2.0, 91.0]}
robot:
  dh:
    convention: standard
    joints:
      - {name: shoulder_pan_joint,  d_m: 0.1625,  alpha_deg: 90}
      - {name: shoulder_lift_joint, a_m: -0.425}
      - {name: elbow_joint,         a_m: -0.3922}
      - {name: wrist_1_joint,       d_m: 0.1333,  alpha_deg: 90}
      - {name: wrist_2_joint,       d_m: 0.0997,  alpha_deg: -90}
      - {name: wrist_3_joint,       d_m: 0.0996}
joint_states: {rate_hz: 200, encoder_noise_rad: 1.0e-5}
camera:
  fx: 610.0
  fy: 610.0
  cx: 321.3
  cy: 238.7
  distortion: [-0.08, 0.05, 0.0004, -0.0003, 0.0]
  frame_rate_hz: )" + std::to_string(fps) + R"(
  format: )" + format + R"(
  noise_sigma: 1.5
  blur_sigma_px: 0.4
  clock_offset_us: 3000
scene:
  view_distance_m: 0.45
  chessboards: [{inner_cols: 9, inner_rows: 6, square_m: 0.025}]
trajectory:
  home_deg: [0, -100, 100, -90, -90, 0]
  preset: )" + preset + R"(
  stations: )" + std::to_string(stations) + R"(
  move_s: 0.8
  dwell_s: 0.4
)" + extra;
}

struct LogContent {
  std::vector<robot::JointState> joint_states;
  std::vector<vision::EncodedImage> images;
  std::vector<int64_t> event_utimes;
};

LogContent ReadLog(const std::string& path) {
  io::LogReader reader(path);
  CHECK(reader.defects().empty());
  LogContent content;
  io::LogEvent event;
  while (reader.Next(&event)) {
    content.event_utimes.push_back(event.utime);
    if (event.channel == "JOINT_STATES") {
      const auto js = io::DecodeJointState(event.data.data(), event.data.size());
      REQUIRE(js.ok());
      content.joint_states.push_back(js.value);
    } else {
      REQUIRE(event.channel == "CAMERA");
      const auto image = io::DecodeImage(event.data.data(), event.data.size());
      REQUIRE(image.ok());
      content.images.push_back(image.value);
    }
  }
  return content;
}

Eigen::Isometry3d PoseFromJson(const Json& j) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const auto& q = j.at("quaternion_wxyz");
  T.linear() = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).toRotationMatrix();
  const auto& t = j.at("translation_m");
  T.translation() = Eigen::Vector3d(t[0], t[1], t[2]);
  return T;
}

TEST_CASE("synth writes a decodable log with the expected counts, order and truth", "[synth]") {
  TempDir dir("synth");
  const std::string scenario = dir.Write("s.yaml", Scenario("general", 3, 10.0, "gray"));
  const test::RunResult r = Handeye("synth " + scenario + " --out " + dir.Path("out"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const LogContent log = ReadLog(dir.Path("out/synth.lcm"));
  const Json truth = Json::parse(test::Slurp(dir.Path("out/truth.json")));
  const Json& synth = truth.at("synth");
  const double duration = synth.at("duration_s");
  CHECK(duration == Approx(0.4 + 3 * (0.8 + 0.4)));
  // Joint states at 200 Hz and frames at 10 Hz over [0, duration], both ends included.
  CHECK(log.joint_states.size() == static_cast<size_t>(std::floor(duration * 200 + 1e-9)) + 1);
  CHECK(log.images.size() == static_cast<size_t>(std::floor(duration * 10 + 1e-9)) + 1);
  CHECK(synth.at("frames").size() == log.images.size());
  CHECK(std::is_sorted(log.event_utimes.begin(), log.event_utimes.end()));
  for (size_t i = 1; i < log.joint_states.size(); ++i) {
    CHECK(log.joint_states[i].utime - log.joint_states[i - 1].utime == 5000);
  }
  CHECK(log.joint_states.front().names == synth.at("joint_names").get<std::vector<std::string>>());
  for (size_t i = 0; i < log.images.size(); ++i) {
    const vision::EncodedImage& image = log.images[i];
    CHECK(image.width == 640);
    CHECK(image.height == 480);
    CHECK(image.format == vision::PixelFormat::kGray);
    // The camera clock runs 3 ms ahead of the robot clock.
    CHECK(image.utime == synth.at("frames")[i].at("robot_utime").get<int64_t>() + 3000);
  }
  const io::CalibrationReport report = io::ParseCalibrationJson(test::Slurp(dir.Path("out/truth.json")),
                                                                dir.Path("out/truth.json"));
  CHECK(report.X.translation().x() == Approx(0.035));
  CHECK(synth.at("rest_intervals").size() == 4);  // home and three stations
}

TEST_CASE("rendered chessboard corners are where the true pose projects them", "[synth]") {
  TempDir dir("synth_corners");
  const std::string scenario = dir.Write("s.yaml", Scenario("calibration_routine", 6, 5.0));
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const LogContent log = ReadLog(synth.log);
  const Json truth = Json::parse(test::Slurp(synth.truth));
  const Json& frames = truth.at("synth").at("frames");
  vision::CameraModel camera;
  camera.fx = camera.fy = 610.0;
  camera.cx = 321.3;
  camera.cy = 238.7;
  camera.distortion << -0.08, 0.05, 0.0004, -0.0003, 0.0;
  vision::ChessboardTarget board;
  board.inner_cols = 9;
  board.inner_rows = 6;
  board.square_m = 0.025;
  std::vector<double> errors;
  int still_frames = 0;
  size_t image_index = 0;
  for (const Json& frame : frames) {
    if (frame.at("dropped").get<bool>()) continue;
    const vision::EncodedImage& encoded = log.images.at(image_index++);
    if (!frame.at("still").get<bool>()) continue;
    ++still_frames;
    const vision::GrayImage gray = vision::Decode(encoded);
    const cv::Mat image(gray.height, gray.width, CV_8UC1, const_cast<uint8_t*>(gray.pixels.data()));
    std::vector<cv::Point2f> corners;
    REQUIRE(cv::findChessboardCorners(image, cv::Size(9, 6), corners));
    cv::cornerSubPix(image, corners, cv::Size(5, 5), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
    const Eigen::Isometry3d T_cam_ref = PoseFromJson(frame.at("T_cam_ref"));
    const std::vector<Eigen::Vector3d> points = board.InnerCorners();
    // Nearest predicted corner for each detection: the test does not depend on OpenCV's order.
    for (const cv::Point2f& c : corners) {
      double best = 1e9;
      for (const Eigen::Vector3d& p : points) {
        const Eigen::Vector2d uv = vision::Project(camera, T_cam_ref * p);
        best = std::min(best, (uv - Eigen::Vector2d(c.x, c.y)).norm());
      }
      errors.push_back(best);
    }
  }
  REQUIRE(still_frames >= 7);
  std::nth_element(errors.begin(), errors.begin() + static_cast<long>(errors.size() / 2), errors.end());
  const double median = errors[errors.size() / 2];
  INFO("median corner error " << median << " px over " << errors.size() << " corners");
  CHECK(median <= kCornerMedianTolPx);
}

TEST_CASE("the targetless scene has enough corners to track", "[synth]") {
  TempDir dir("synth_targetless");
  const std::string scenario = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_targetless.yaml";
  // Only the first second of the example: enough frames, little rendering.
  std::string text = test::Slurp(scenario);
  text.replace(text.find("  stations: 10"), 14, "  stations: 2");
  text.replace(text.find("  move_s: 1.5"), 13, "  move_s: 0.4");
  const std::string path = dir.Write("targetless.yaml", text);
  const test::RunResult r = Handeye("synth " + path + " --out " + dir.Path("out"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const LogContent log = ReadLog(dir.Path("out/synth.lcm"));
  REQUIRE(log.images.size() >= 3);
  for (size_t i : {size_t{0}, log.images.size() / 2, log.images.size() - 1}) {
    const vision::GrayImage gray = vision::Decode(log.images[i]);
    const cv::Mat image(gray.height, gray.width, CV_8UC1, const_cast<uint8_t*>(gray.pixels.data()));
    std::vector<cv::Point2f> corners;
    cv::goodFeaturesToTrack(image, corners, 500, 0.01, 10.0);
    INFO("frame " << i << ": " << corners.size() << " corners");
    CHECK(static_cast<int>(corners.size()) >= kMinTrackableCorners);
  }
}

// An example scenario copied into dir/scenarios (beside dir/robots, so that its relative URDF
// path resolves) with the value of each `key: ` line in `values` replaced; returns its path.
std::string CopyExample(const TempDir& dir, const std::string& name,
                        const std::vector<std::pair<std::string, std::string>>& values) {
  std::string text =
      test::Slurp(std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/" + name);
  for (const auto& [key, value] : values) {
    const size_t at = text.find(key + ": ");
    REQUIRE(at != std::string::npos);
    text.replace(at, text.find('\n', at) - at, key + ": " + value);
  }
  std::filesystem::create_directories(dir.path() / "scenarios");
  std::filesystem::create_directories(dir.path() / "robots");
  std::filesystem::copy_file(std::string(HANDEYE_SOURCE_DIR) + "/config/robots/panda.urdf",
                             dir.path() / "robots" / "panda.urdf",
                             std::filesystem::copy_options::overwrite_existing);
  return dir.Write("scenarios/" + name, text);
}

TEST_CASE("every example scenario synthesises", "[synth][examples]") {
  // The examples are documentation: each must stay valid and reachable. One frame a second
  // keeps the test fast; everything else (robot, IK of the preset, scene) is as shipped.
  const char* name = GENERATE("ur5e_chessboard.yaml", "ur5e_general.yaml", "ur5e_pure_rotation.yaml",
                              "ur5e_pure_translation.yaml", "ur5e_single_axis.yaml",
                              "panda_eye_to_hand.yaml", "ur5e_targetless.yaml");
  TempDir dir("synth_examples");
  const std::string path = CopyExample(dir, name, {{"frame_rate_hz", "1"}});
  const test::RunResult r = Handeye("synth " + path + " --out " + dir.Path("out"));
  INFO(name << ": " << r.output);
  REQUIRE(r.exit_code == 0);
  const Json truth = Json::parse(test::Slurp(dir.Path("out/truth.json")));
  CHECK(truth.at("synth").at("frames").size() >= 5);
}

TEST_CASE("eye-to-hand presets give their Table 1 case too", "[synth][calibrate]") {
  // Eye-to-hand the hand motion is T_base_ee(i) T_base_ee(j)^-1: a pure rotation is a swing
  // about the base origin, not about the flange.
  const Table1Case c = GENERATE(Table1Case{"pure_rotation", 0, "motions:     pure-rotation"},
                                Table1Case{"pure_translation", 3, "motions:     pure-translation"},
                                Table1Case{"single_axis", 3, "motions:     single-axis"});
  TempDir dir("synth_table1_eth");
  const std::string path = CopyExample(dir, "panda_eye_to_hand.yaml",
                                       {{"frame_rate_hz", "5"}, {"preset", c.preset},
                                        {"stations", "6"}, {"max_angle_deg", "10"}});
  REQUIRE(Handeye("synth " + path + " --out " + dir.Path("out")).exit_code == 0);
  const test::RunResult r = Handeye("calibrate --log " + dir.Path("out/synth.lcm") + " --config " +
                                    path + " --time-offset 0.012");
  INFO(r.output);
  CHECK(r.exit_code == c.exit_code);
  CHECK_THAT(r.output, Contains(c.motion_case));
}

TEST_CASE("a --setup that contradicts the configuration is refused", "[synth][calibrate]") {
  TempDir dir("synth_setup");
  const std::string scenario = dir.Write("s.yaml", Scenario("general", 3, 4.0));
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r = Handeye("calibrate --log " + synth.log + " --config " +
                                    scenario + " --setup eye-to-hand");
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("--setup eye-to-hand contradicts"));
}

TEST_CASE("synth is deterministic: same scenario, same bytes", "[synth]") {
  TempDir dir("synth_determinism");
  const std::string scenario = dir.Write(
      "s.yaml", Scenario("general", 2, 4.0, "mjpeg", "") + "\n");
  REQUIRE(Handeye("synth " + scenario + " --out " + dir.Path("a")).exit_code == 0);
  REQUIRE(Handeye("synth " + scenario + " --out " + dir.Path("b")).exit_code == 0);
  CHECK(test::Slurp(dir.Path("a/synth.lcm")) == test::Slurp(dir.Path("b/synth.lcm")));
  CHECK(test::Slurp(dir.Path("a/truth.json")) == test::Slurp(dir.Path("b/truth.json")));
  std::string other = test::Slurp(scenario);
  other.replace(other.find("seed: 4"), 7, "seed: 5");
  REQUIRE(Handeye("synth " + dir.Write("t.yaml", other) + " --out " + dir.Path("c")).exit_code == 0);
  CHECK(test::Slurp(dir.Path("a/synth.lcm")) != test::Slurp(dir.Path("c/synth.lcm")));
}

TEST_CASE("a malformed scenario is named with key and line, nothing is written", "[synth]") {
  TempDir dir("synth_bad");
  std::string text = Scenario("general", 2, 4.0);
  text.replace(text.find("  fy: 610.0"), 11, "  fy: sixhundred");
  const test::RunResult r =
      Handeye("synth " + dir.Write("bad.yaml", text) + " --out " + dir.Path("out"));
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("bad.yaml:17: 'camera.fy' = 'sixhundred' is not a number"));
  CHECK_FALSE(std::filesystem::exists(dir.Path("out/synth.lcm")));
  SECTION("a home the robot cannot take") {
    std::string wrong = Scenario("general", 2, 4.0);
    wrong.replace(wrong.find("[0, -100, 100, -90, -90, 0]"), 27, "[0, -100, 100, -90, -90]");
    const test::RunResult w =
        Handeye("synth " + dir.Write("wrong.yaml", wrong) + " --out " + dir.Path("out"));
    CHECK(w.exit_code == 2);
    CHECK_THAT(w.output, Contains("wrong.yaml:30: 'trajectory.home' has 5 joints but the robot has 6"));
  }
  SECTION("a robot whose URDF cannot be read") {
    std::string urdf = Scenario("general", 2, 4.0);
    const size_t from = urdf.find("robot:\n");
    const size_t to = urdf.find("joint_states:");
    urdf.replace(from, to - from, "robot:\n  urdf: {file: absent.urdf, base_link: base, tip_link: tool0}\n");
    const test::RunResult k =
        Handeye("synth " + dir.Write("urdf.yaml", urdf) + " --out " + dir.Path("out"));
    INFO(k.output);
    CHECK(k.exit_code == 2);
    CHECK_THAT(k.output, Contains("handeye synth: " + dir.Path("absent.urdf") + ": cannot open URDF file"));
  }
  SECTION("a scene the camera does not see at home") {
    std::string away = Scenario("general", 2, 4.0);
    away.replace(away.find("scene:\n"), 7,
                 "scene:\n  pose: {translation_m: [50, 50, 50], rpy_deg: [0, 0, 0]}\n");
    const std::string path = dir.Write("away.yaml", away);
    const test::RunResult a = Handeye("synth " + path + " --out " + dir.Path("out"));
    INFO(a.output);
    CHECK(a.exit_code == 2);
    CHECK_THAT(a.output, Contains("handeye synth: bad input:\n" + path +
                                  ": trajectory preset general: the scene is not in view at home"));
  }
  CHECK_FALSE(std::filesystem::exists(dir.Path("out/synth.lcm")));
}

// The calibration dir/`file` and its errors against the truth `handeye synth` wrote for the
// log: rotation in degrees, translation in metres.
struct TruthError {
  io::CalibrationReport truth, cal;
  double rotation_deg = 0.0;
  double translation_m = 0.0;
};
// The predicted 1-sigma of a result (square roots of the traces of its covariance's rotation
// and translation blocks, as the status test takes them) against its error to the truth:
// the prediction holds when the error is within three of them.
void CheckPredictedSigma(const TruthError& e) {
  const double rotation_deg = std::sqrt(e.cal.covariance.topLeftCorner<3, 3>().trace()) * 180.0 / M_PI;
  const double translation_m = std::sqrt(e.cal.covariance.bottomRightCorner<3, 3>().trace());
  INFO("error " << e.rotation_deg << " deg, " << e.translation_m << " m; predicted 1-sigma " << rotation_deg
                << " deg, " << translation_m << " m");
  CHECK(e.rotation_deg < 3.0 * rotation_deg);
  CHECK(e.translation_m < 3.0 * translation_m);
}

TruthError ErrorToTruth(const test::SynthLog& synth, const TempDir& dir, const std::string& file) {
  TruthError e;
  e.truth = io::ParseCalibrationJson(test::Slurp(synth.truth), "truth");
  e.cal = io::ParseCalibrationJson(test::Slurp(dir.Path(file)), file);
  e.rotation_deg = core::RotationAngle(e.truth.X.linear().transpose() * e.cal.X.linear()) * 180.0 / M_PI;
  e.translation_m = (e.truth.X.translation() - e.cal.X.translation()).norm();
  return e;
}

TEST_CASE("calibrate --log recovers X from a synthetic log", "[synth][calibrate]") {
  TempDir dir("synth_calibrate");
  const std::string scenario = dir.Write("s.yaml", Scenario("calibration_routine", 8, 5.0));
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r =
      Handeye("calibrate --log " + synth.log + " --config " + scenario +
              " --time-offset -0.003 --output " + dir.Path("cal.json") + " --truth " +
              synth.truth);
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("9 stations"));
  const io::CalibrationReport truth =
      io::ParseCalibrationJson(test::Slurp(synth.truth), "truth");
  const io::CalibrationReport cal = io::ParseCalibrationJson(test::Slurp(dir.Path("cal.json")), "cal");
  CHECK(core::RotationAngle(truth.X.linear().transpose() * cal.X.linear()) * 180.0 / M_PI <
        kLogCalibRotTolDeg);
  CHECK((truth.X.translation() - cal.X.translation()).norm() < kLogCalibTransTolM);
  // A configuration without the world's hand_eye and trajectory (handeyed's kind) does as well.
  std::string config = test::Slurp(scenario);
  for (const std::string key : {"hand_eye:", "trajectory:"}) {
    const size_t at = config.find("\n" + key);
    REQUIRE(at != std::string::npos);
    size_t end = at + 1;
    do {
      end = config.find('\n', end + 1);
    } while (end != std::string::npos && end + 1 < config.size() &&
             (config[end + 1] == ' ' || config[end + 1] == '#'));
    config.erase(at, end == std::string::npos ? std::string::npos : end - at);
  }
  REQUIRE(config.find("hand_eye:") == std::string::npos);
  const test::RunResult c = Handeye("calibrate --log " + synth.log + " --config " +
                                    dir.Write("config.yaml", config) +
                                    " --time-offset -0.003 --output " + dir.Path("cal2.json"));
  INFO(c.output);
  REQUIRE(c.exit_code == 0);
  const io::CalibrationReport cal2 =
      io::ParseCalibrationJson(test::Slurp(dir.Path("cal2.json")), "cal2");
  CHECK(cal2.X.isApprox(cal.X, 1e-12));
}

// The seed paper's targetless mode on its textured, target-free scenario: points tracked
// through every frame of a routine that never stops, keyframes on the moving arm, the
// reconstruction up to scale and X solved with the scale. The bounds are 0.3 deg and
// 3 mm; measured (2026-12-17, seeds 21 to 24): 0.003 to 0.009 deg, 0.04 to 0.11 mm, within
// 2.4 predicted sigma (the sandwich over the reconstruction's joint pose covariance), so the
// status is full. With the focal length 2 % wrong the reconstruction no longer fits the
// robot's motions, the status test sees it in the residuals and says partial.
TEST_CASE("calibrate --log without a target tracks points, reconstructs up to scale and recovers X",
          "[synth][calibrate][targetless]") {
  TempDir dir("synth_calibrate_targetless");
  const std::string scenario = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_targetless.yaml";
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r =
      Handeye("calibrate --log " + synth.log + " --config " + scenario +
              " --output " + dir.Path("cal.json") + " --truth " + synth.truth +
              " --save-stations " + dir.Path("stations"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);  // full
  CHECK_THAT(r.output, Contains("targetless: 1 segment(s) of unknown scale: segment 0 from first keyframes"));
  CHECK_THAT(r.output, Contains("status:      full (method refined)"));
  const TruthError e = ErrorToTruth(synth, dir, "cal.json");
  const io::CalibrationReport& cal = e.cal;
  CHECK(e.rotation_deg < 0.05);
  CHECK(e.translation_m < 0.0005);
  CheckPredictedSigma(e);
  REQUIRE(cal.scale.has_value());
  // The scale against the truth: the keyframes' camera centres in the base frame
  // (T_base_ee X, the true X) against those of the reconstruction, their distances from the
  // first keyframe summed. Measured (2026-12-17): 0.23 % off (0.020645 against 0.020691).
  const std::vector<io::StampedPose> robot = io::ReadPoseFile(dir.Path("stations/base_T_ee.tum"));
  const std::vector<io::StampedPose> sfm = io::ReadPoseFile(dir.Path("stations/cam_T_target.tum"));
  REQUIRE(robot.size() == sfm.size());
  REQUIRE(robot.size() >= 10);
  double metres = 0.0, units = 0.0;
  for (size_t k = 1; k < robot.size(); ++k) {
    metres += ((robot[k].T * e.truth.X).translation() - (robot[0].T * e.truth.X).translation()).norm();
    units += (sfm[k].T.inverse().translation() - sfm[0].T.inverse().translation()).norm();
  }
  const double true_scale = metres / units;
  INFO("scale " << *cal.scale << " m per unit, true " << true_scale);
  CHECK(std::abs(*cal.scale / true_scale - 1.0) < 0.01);
  // The saved stations calibrate again from pose files, with the same result.
  const test::RunResult again = Handeye("calibrate --base-T-ee " + dir.Path("stations/base_T_ee.tum") +
                                        " --cam-T-target " + dir.Path("stations/cam_T_target.tum") +
                                        " --scale unknown --output " + dir.Path("again.json"));
  INFO(again.output);
  CHECK(again.exit_code == 0);  // full: pose files do not say the poses were reconstructed
  const TruthError e2 = ErrorToTruth(synth, dir, "again.json");
  CHECK(e2.rotation_deg < 0.3);
  CHECK(e2.translation_m < 0.003);
  // Intrinsics 2 % wrong in focal length (the paper claims tolerance to rough intrinsics):
  // measured 0.20 deg and 11 mm (0.009 deg and 0.08 mm with the right ones), 24 times the
  // predicted sigma: the residuals are 12 times what the reconstruction's covariance says,
  // and the status says partial, naming that.
  std::string rough = test::Slurp(scenario);
  for (const std::string key : {"fx: 610.0", "fy: 610.0"}) {
    REQUIRE(rough.find(key) != std::string::npos);
    rough.replace(rough.find(key), key.size(), key.substr(0, 4) + "622.2");
  }
  const test::RunResult f = Handeye("calibrate --log " + synth.log + " --config " +
                                    dir.Write("rough.yaml", rough) + " --output " + dir.Path("rough.json"));
  INFO(f.output);
  REQUIRE(f.exit_code == 3);
  CHECK_THAT(f.output, Contains("the reconstruction does not fit the robot's motions"));
  const TruthError off = ErrorToTruth(synth, dir, "rough.json");
  CHECK(off.rotation_deg < 0.3);
  CHECK(off.translation_m < 0.015);
  // --mode target on a scene without a target is refused with the configuration named.
  const test::RunResult t = Handeye("calibrate --log " + synth.log + " --config " +
                                    scenario + " --mode target");
  CHECK(t.exit_code == 2);
  CHECK_THAT(t.output, Contains(scenario));
  const test::RunResult bad = Handeye("calibrate --log " + synth.log + " --config " +
                                      scenario + " --mode sfm");
  CHECK(bad.exit_code == 2);
  CHECK_THAT(bad.output, Contains("--mode must be auto, target or targetless, got 'sfm'"));
  // Eye-to-hand: the camera does not move through the scene, there is nothing to reconstruct.
  std::string text = test::Slurp(scenario);
  const size_t at = text.find("setup: eye-in-hand");
  REQUIRE(at != std::string::npos);
  text.replace(at, 18, "setup: eye-to-hand");
  const test::RunResult eth = Handeye("calibrate --log " + synth.log + " --config " +
                                      dir.Write("eye_to_hand.yaml", text));
  CHECK(eth.exit_code == 2);
  CHECK_THAT(eth.output, Contains("eye-in-hand only"));
}

// The seed's Experiment 1: one routine of 16 well-spread stations over a chessboard,
// calibrated (a) in target mode and (b) from the same images without the board's model:
// --points target-corners reconstructs the detector's corners up to scale, as the paper did
// ("the same points, extracted from the calibration grid, but not its 3D model"). The corners'
// errors are independent from view to view, so the reconstruction's joint pose covariance
// weights the hand-eye fit (generalised least squares). Measured (2026-12-17, chessboard
// seeds 7 to 10; this log is seed 7): targetless 0.0079 / 0.0146 / 0.0099 / 0.0064 deg and
// 0.056 / 0.055 / 0.082 / 0.018 mm, 1-sigma 0.013 deg and 0.12 mm; target mode 0.0052 /
// 0.0144 / 0.0098 / 0.0065 deg and 0.025 / 0.059 / 0.043 / 0.009 mm, 1-sigma 0.0072 to 0.0084
// deg and 0.031 to 0.036 mm. So the errors are 0.9 to 2.2 times the target mode's (RMS over
// the seeds: 1.06 in rotation, 1.48 in translation); the sigmas 1.5 to 1.8 and 3.5 to 3.8
// times. Fitted station by station, the translation errors were 0.25 / 0.18 / 0.11 / 0.06 mm.
TEST_CASE("Experiment 1: the chessboard's corners without its model calibrate close to the target mode",
          "[synth][calibrate][targetless]") {
  TempDir dir("synth_calibrate_experiment1");
  const std::string scenario = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_chessboard.yaml";
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const std::string log = " --log " + synth.log + " --config " + scenario;
  const test::RunResult target = Handeye("calibrate" + log + " --mode target --output " + dir.Path("target.json"));
  INFO(target.output);
  REQUIRE(target.exit_code == 0);
  const test::RunResult corners =
      Handeye("calibrate" + log + " --mode targetless --points target-corners --output " + dir.Path("corners.json") +
              " --save-stations " + dir.Path("stations"));
  INFO(corners.output);
  REQUIRE(corners.exit_code == 0);  // full
  CHECK_THAT(corners.output, Contains("16 stations (keyframes not posed: 0)"));
  CHECK_THAT(corners.output, Contains("targetless: 1 segment(s) of unknown scale"));
  CHECK_THAT(corners.output, Contains("tracks at the keyframes: 54 54 54"));
  const TruthError t = ErrorToTruth(synth, dir, "target.json");
  const TruthError c = ErrorToTruth(synth, dir, "corners.json");
  CheckPredictedSigma(t);
  CheckPredictedSigma(c);
  CHECK(c.rotation_deg < 0.3);
  CHECK(c.translation_m < 0.003);
  const double target_rotation = std::sqrt(t.cal.covariance.topLeftCorner<3, 3>().trace());
  const double corners_rotation = std::sqrt(c.cal.covariance.topLeftCorner<3, 3>().trace());
  const double target_translation = std::sqrt(t.cal.covariance.bottomRightCorner<3, 3>().trace());
  const double corners_translation = std::sqrt(c.cal.covariance.bottomRightCorner<3, 3>().trace());
  INFO("sigma ratios: rotation " << corners_rotation / target_rotation << ", translation "
                                 << corners_translation / target_translation);
  CHECK(corners_rotation < 3.0 * target_rotation);
  CHECK(corners_translation < 5.0 * target_translation);
  INFO("error ratios: rotation " << c.rotation_deg / t.rotation_deg << ", translation "
                                 << c.translation_m / t.translation_m);
  CHECK(c.rotation_deg < 3.0 * t.rotation_deg);
  CHECK(c.translation_m < 3.0 * t.translation_m);
  // The scale against the truth: the camera centres' distances from the first station in the
  // base frame (the true X) against the reconstruction's.
  REQUIRE(c.cal.scale.has_value());
  const std::vector<io::StampedPose> robot = io::ReadPoseFile(dir.Path("stations/base_T_ee.tum"));
  const std::vector<io::StampedPose> sfm = io::ReadPoseFile(dir.Path("stations/cam_T_target.tum"));
  REQUIRE(robot.size() == sfm.size());
  double metres = 0.0, units = 0.0;
  for (size_t k = 1; k < robot.size(); ++k) {
    metres += ((robot[k].T * c.truth.X).translation() - (robot[0].T * c.truth.X).translation()).norm();
    units += (sfm[k].T.inverse().translation() - sfm[0].T.inverse().translation()).norm();
  }
  INFO("scale " << *c.cal.scale << " m per unit, true " << metres / units);
  CHECK(std::abs(*c.cal.scale / (metres / units) - 1.0) < 0.001);
  // The corners need the target mode's detector, the target in the configuration and the
  // targetless mode.
  const test::RunResult without = Handeye("calibrate" + log + " --mode target --points target-corners");
  CHECK(without.exit_code == 2);
  CHECK_THAT(without.output, Contains("--points target-corners needs the targetless mode"));
  const test::RunResult bad = Handeye("calibrate" + log + " --mode targetless --points sift");
  CHECK(bad.exit_code == 2);
  CHECK_THAT(bad.output, Contains("--points must be tracked or target-corners, got 'sift'"));
  const std::string textured = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_targetless.yaml";
  const test::RunResult no_target = Handeye("calibrate --log " + synth.log + " --config " + textured +
                                            " --mode targetless --points target-corners");
  CHECK(no_target.exit_code == 2);
  CHECK_THAT(no_target.output, Contains(textured));
}

// The chessboard routine's seed 10 with its points tracked: among the tracks near the focus of
// expansion (the arm moves the camera towards the board) one was triangulated 1e-4 units in
// front of a later keyframe's centre. Its Jacobian there (1 / depth) swamped the reduced camera
// system of the reconstruction's covariance: rounding made it indefinite, the segment had no
// covariance, and the status fell to partial ("the correlated errors of 81 of the 81 stations
// ... are not in the predicted sigma") with the result 0.067 deg and 0.87 mm off. The
// reconstruction does not use an observation at less than 1e-3 of its point's largest depth.
TEST_CASE("calibrate --log targetless: a point just in front of a keyframe's centre leaves the result full",
          "[synth][calibrate][targetless]") {
  TempDir dir("synth_calibrate_near_point");
  std::string text = test::Slurp(std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_chessboard.yaml");
  const std::string seed = "\nseed: 7\n";
  REQUIRE(text.find(seed) != std::string::npos);
  text.replace(text.find(seed), seed.size(), "\nseed: 10\n");
  const std::string scenario = dir.Write("seed10.yaml", text);
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r = Handeye("calibrate --log " + synth.log + " --config " + scenario +
                                    " --mode targetless --output " + dir.Path("cal.json"));
  INFO(r.output);
  CHECK(r.exit_code == 0);  // full
  CHECK_THAT(r.output, Contains("status:      full"));
  const TruthError e = ErrorToTruth(synth, dir, "cal.json");
  CHECK(e.rotation_deg < 0.3);
  CHECK(e.translation_m < 0.003);
  CheckPredictedSigma(e);
}

// A small target's corners: the AprilTag board's 4 tags give 16, fewer than the
// reconstruction's usual 40 to start and 20 to pose a keyframe; matched by index, all of them
// start and pose it. Measured (2026-12-17): full, 0.018 deg and 0.17 mm off (1-sigma 0.053 deg
// and 0.43 mm); target mode 0.016 deg and 0.34 mm (1-sigma 0.031 deg and 0.21 mm).
TEST_CASE("targetless from an AprilTag board's 16 corners", "[synth][calibrate][targetless]") {
  TempDir dir("synth_calibrate_apriltag_corners");
  const std::string scenario = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_apriltag.yaml";
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r = Handeye("calibrate --log " + synth.log + " --config " + scenario +
                                    " --mode targetless --points target-corners --output " + dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("tracks at the keyframes: 16 16 16"));
  CHECK_THAT(r.output, Contains("(keyframes not posed: 0)"));
  const TruthError e = ErrorToTruth(synth, dir, "cal.json");
  CheckPredictedSigma(e);
  CHECK(e.rotation_deg < 0.3);
  CHECK(e.translation_m < 0.003);
}

// The seed's Experiment 2 setting: few stations (five moves with the arm still at each end),
// points tracked through the moves between them; keyframes at the stations and on the moving
// arm. Measured (2026-12-17): 6 still periods, 24 keyframes, full, within 3 predicted sigma.
TEST_CASE("calibrate --log targetless from five stations with the points tracked through the moves",
          "[synth][calibrate][targetless]") {
  TempDir dir("synth_calibrate_targetless_few");
  std::string text = test::Slurp(std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_targetless.yaml");
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"  profile: continuous", "  profile: quintic\n  dwell_s: 0.6"}, {"  stations: 10", "  stations: 5"}}) {
    REQUIRE(text.find(from) != std::string::npos);
    text.replace(text.find(from), from.size(), to);
  }
  const std::string scenario = dir.Write("few.yaml", text);
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r = Handeye("calibrate --log " + synth.log + " --config " + scenario +
                                    " --output " + dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("6 still periods"));
  CHECK_THAT(r.output, Contains("targetless: 1 segment(s)"));
  const TruthError e = ErrorToTruth(synth, dir, "cal.json");
  CHECK(e.rotation_deg < 0.3);
  CHECK(e.translation_m < 0.003);
  CheckPredictedSigma(e);
  // Both moving-keyframe thresholds 0: keyframes at the still periods only, as the daemon
  // takes them (a station where the last keyframe was is skipped).
  const test::RunResult still = Handeye("calibrate --log " + synth.log + " --config " +
                                        dir.Write("still.yaml", text + "daemon:\n  keyframe_rotation_deg: 0\n"
                                                                       "  keyframe_translation_m: 0\n") +
                                        " --output " + dir.Path("still.json"));
  INFO(still.output);
  CHECK_THAT(still.output, Contains("6 still periods (6 images without joint states around them), 6 stations"));
}

// Tracking lost halfway: two seconds of black frames in the middle of the targetless routine
// (a lamp switched off, a lens cap), and before them every other frame for a second with its
// JPEG cut short (a driver's glitch: each named and skipped). The keyframes in the dark see nothing, the reconstruction
// cannot go on, and a second segment with its own scale and world frame starts after the
// dark. Both segments are calibrated together, each with its scale and reference frame, and
// the result still meets the bounds.
TEST_CASE("calibrate --log targetless survives a run of dark frames with a second segment",
          "[synth][calibrate][targetless]") {
  TempDir dir("synth_calibrate_targetless_dark");
  const std::string scenario = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_targetless.yaml";
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  int corrupted = 0;
  {
    io::LogReader reader(synth.log);
    io::LogWriter writer(dir.Path("dark.lcm"));
    io::LogEvent event;
    const int64_t t0 = reader.Info(0).utime;
    int darkened = 0, camera_frames = 0;
    for (size_t i = 0; i < reader.size(); ++i) {
      event.utime = reader.Info(i).utime;
      event.channel = reader.Info(i).channel;
      reader.ReadData(i, &event.data);
      const double t = 1e-6 * static_cast<double>(event.utime - t0);
      if (event.channel == "CAMERA" && t > 3.0 && t < 4.0 && ++camera_frames % 2 == 0) {
        // Every other frame for a second has a JPEG that is garbage (a camera driver's
        // glitch): named, skipped, the tracks predicted across the gaps, and a keyframe that
        // falls on one taken from the next frame instead. Cut to half its length (libjpeg
        // itself only warns and fills the rest with grey), or to its first bytes.
        auto image = io::DecodeImage(event.data.data(), event.data.size());
        REQUIRE(image.ok());
        image.value.data.resize(corrupted % 2 == 0 ? image.value.data.size() / 2 : 20);
        event.data = io::EncodeImage(image.value);
        ++corrupted;
      }
      if (event.channel == "CAMERA" && t > 6.0 && t < 8.0) {
        const auto image = io::DecodeImage(event.data.data(), event.data.size());
        REQUIRE(image.ok());
        const vision::GrayImage black{image.value.width, image.value.height,
                                      std::vector<uint8_t>(static_cast<size_t>(image.value.width * image.value.height), 3)};
        event.data = io::EncodeImage(vision::Encode(black, vision::PixelFormat::kGray, image.value.utime));
        ++darkened;
      }
      writer.Write(event.utime, event.channel, event.data.data(), event.data.size());
    }
    writer.Close();
    REQUIRE(darkened > 50);
    REQUIRE(corrupted >= 5);
  }
  const test::RunResult r = Handeye("calibrate --log " + dir.Path("dark.lcm") + " --config " + scenario +
                                    " --output " + dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("targetless: 2 segment(s) of unknown scale"));
  CHECK_THAT(r.output, Contains("could not be posed: 0 structure points seen"));
  CHECK_THAT(r.output, !Contains("not used"));
  CHECK_THAT(r.output, Contains("corrupt JPEG") && Contains("Premature end of JPEG file"));
  CHECK_THAT(r.output, Contains(std::to_string(corrupted) + " with corrupt pixels"));
  CHECK_THAT(r.output, Contains("taken from the next image after an unusable one)"));
  const TruthError e = ErrorToTruth(synth, dir, "cal.json");
  CHECK(e.cal.scales.size() == 2);
  CHECK(e.rotation_deg < 0.3);
  CHECK(e.translation_m < 0.003);
  CheckPredictedSigma(e);
}

// Table 1 with the scale: pure translations determine R_X and the scale only, and the
// targetless mode says so. (Two keyframes from one place would let the reconstruction start
// from a baseline of noise: the routine's first stations are at home, and the keyframe
// selection skips a keyframe where the last one was.) Measured (2026-12-17): rotation 0.18 deg
// off, the scale within 1 % of the first baseline's true length (0.0390 against 0.0385 m).
TEST_CASE("calibrate --log targetless on pure translations gives the rotation and the scale only",
          "[synth][calibrate][targetless]") {
  TempDir dir("synth_calibrate_targetless_translation");
  const std::string scenario = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_pure_translation.yaml";
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r =
      Handeye("calibrate --log " + synth.log + " --config " + scenario +
              " --mode targetless --output " + dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 3);
  CHECK_THAT(r.output, Contains("pure-translation: pure translations: rotation only"));
  const TruthError e = ErrorToTruth(synth, dir, "cal.json");
  const io::CalibrationReport& cal = e.cal;
  CHECK(e.rotation_deg < 0.6);
  CHECK(cal.observability.translation == core::TranslationObservability::kNone);
  REQUIRE(cal.scale.has_value());
  // The first keyframes are a few centimetres apart: metres per unit of that order.
  CHECK(*cal.scale > 0.01);
  CHECK(*cal.scale < 0.1);
}

TEST_CASE("calibrate --log recovers X with an AprilTag board as the target", "[synth][calibrate]") {
  TempDir dir("synth_calibrate_apriltag");
  const std::string scenario = std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/ur5e_apriltag.yaml";
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r =
      Handeye("calibrate --log " + synth.log + " --config " + scenario +
              " --output " + dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const io::CalibrationReport truth =
      io::ParseCalibrationJson(test::Slurp(synth.truth), "truth");
  const io::CalibrationReport cal = io::ParseCalibrationJson(test::Slurp(dir.Path("cal.json")), "cal");
  CHECK(core::RotationAngle(truth.X.linear().transpose() * cal.X.linear()) * 180.0 / M_PI <
        kLogCalibRotTolDeg);
  CHECK((truth.X.translation() - cal.X.translation()).norm() < kLogCalibTransTolM);
}

TEST_CASE("calibrate --log applies the time offset with the right sign", "[synth][calibrate]") {
  // The camera clock runs 0.3 s ahead of the robot's, close to the 0.4 s dwell: with the right
  // offset every image stamp lands in its rest; with the opposite sign most land in the moves,
  // so the still periods fall apart and the result is wrong or refused.
  TempDir dir("synth_offset");
  std::string text = Scenario("calibration_routine", 8, 10.0);
  text.replace(text.find("clock_offset_us: 3000"), 21, "clock_offset_us: 300000");
  const std::string scenario = dir.Write("s.yaml", text);
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const std::string inputs = "calibrate --log " + synth.log + " --config " + scenario +
                             " --output " + dir.Path("cal.json") + " --truth " + synth.truth;
  const test::RunResult right = Handeye(inputs + " --time-offset -0.3");
  INFO(right.output);
  REQUIRE(right.exit_code == 0);
  const io::CalibrationReport truth =
      io::ParseCalibrationJson(test::Slurp(synth.truth), "truth");
  const io::CalibrationReport cal = io::ParseCalibrationJson(test::Slurp(dir.Path("cal.json")), "cal");
  CHECK((truth.X.translation() - cal.X.translation()).norm() < kLogCalibTransTolM);
  std::filesystem::remove(dir.Path("cal.json"));
  const test::RunResult wrong = Handeye(inputs + " --time-offset 0.3");
  INFO(wrong.output);
  if (wrong.exit_code == 0) {
    const io::CalibrationReport bad = io::ParseCalibrationJson(test::Slurp(dir.Path("cal.json")), "cal");
    CHECK((truth.X.translation() - bad.X.translation()).norm() > 10 * kLogCalibTransTolM);
  } else {
    // Refused (too few stations: 2) or reported for what it is (3: the stations pair images
    // with poses from the moves, and no X fits them).
    CHECK((wrong.exit_code == 2 || wrong.exit_code == 3));
  }
}

TEST_CASE("calibrate --log survives a damaged log and says what it skipped", "[synth][calibrate]") {
  TempDir dir("synth_damaged");
  const std::string scenario = dir.Write("s.yaml", Scenario("calibration_routine", 8, 5.0));
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  // Three images stamped a second back in time (a camera clock that jumped) and one an hour
  // ahead (a corrupted stamp, which would make every image after it look out of order):
  // refused, each named, as the daemon refuses them.
  int restamped = 0;
  {
    io::LogReader reader(synth.log);
    io::LogWriter writer(dir.Path("restamped.lcm"));
    io::LogEvent event;
    int images = 0;
    for (size_t i = 0; i < reader.size(); ++i) {
      event.utime = reader.Info(i).utime;
      event.channel = reader.Info(i).channel;
      reader.ReadData(i, &event.data);
      if (event.channel == "CAMERA" && ++images % 10 == 0 && restamped < 4) {
        auto image = io::DecodeImage(event.data.data(), event.data.size());
        REQUIRE(image.ok());
        image.value.utime += restamped == 1 ? 3'600'000'000 : -1'000'000;
        event.data = io::EncodeImage(image.value);
        ++restamped;
      }
      writer.Write(event.utime, event.channel, event.data.data(), event.data.size());
    }
    writer.Close();
    REQUIRE(restamped == 4);
  }
  std::string bytes = test::Slurp(dir.Path("restamped.lcm"));
  // Garbage in the middle (between events or inside one: the reader resynchronises) and the
  // last event cut short, as a logger killed mid-write leaves it.
  bytes.insert(bytes.size() / 2, std::string(1000, '\x5a'));
  bytes.resize(bytes.size() - 100);
  const std::string damaged = dir.Write("damaged.lcm", bytes);
  const test::RunResult r = Handeye("calibrate --log " + damaged + " --config " + scenario +
                                    " --time-offset -0.003 --truth " + synth.truth);
  INFO(r.output);
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("log defects"));
  CHECK_THAT(r.output, !Contains(" 0 log defects"));
  // Each defect named once, with the log and where: "LOG: truncated event at byte N (...)".
  CHECK_THAT(r.output, Contains("warning: " + damaged + ": truncated event at byte "));
  CHECK_THAT(r.output, Contains("warning: " + damaged + ": garbage at byte "));
  CHECK_THAT(r.output, Contains("us is not after the previous image's; skipped"));
  CHECK_THAT(r.output, Contains("ms ahead of the log's clock (at most daemon.max_stamp_ahead_s); skipped"));
  CHECK_THAT(r.output, Contains("4 more skipped for their stamps"));
  CHECK_THAT(r.output, Contains("status:      full"));
  SECTION("a log that is not a log") {
    const test::RunResult g = Handeye("calibrate --log " + dir.Write("junk.lcm", std::string(5000, 'x')) +
                                      " --config " + scenario);
    CHECK(g.exit_code == 2);
    CHECK_THAT(g.output, Contains("too few stations from"));
  }
  SECTION("a missing log") {
    const test::RunResult m = Handeye("calibrate --log " + dir.Path("nope.lcm") + " --config " + scenario);
    CHECK(m.exit_code == 2);
    CHECK_THAT(m.output, Contains(dir.Path("nope.lcm")));
  }
}

TEST_CASE("calibrate --log on the Table 1 presets says what is not observable", "[synth][calibrate]") {
  const Table1Case c = GENERATE(Table1Case{"pure_translation", 3, "motions:     pure-translation"},
                                Table1Case{"single_axis", 3, "motions:     single-axis"},
                                Table1Case{"pure_rotation", 0, "motions:     pure-rotation"});
  TempDir dir("synth_table1");
  const std::string scenario = dir.Write("s.yaml", Scenario(c.preset, 5, 5.0));
  const test::SynthLog synth = test::SharedSynthLog(scenario);
  const test::RunResult r = Handeye("calibrate --log " + synth.log +
                                    " --config " + scenario + " --time-offset -0.003");
  INFO(r.output);
  CHECK(r.exit_code == c.exit_code);
  CHECK_THAT(r.output, Contains(c.motion_case));
}

}  // namespace
}  // namespace handeye::app
