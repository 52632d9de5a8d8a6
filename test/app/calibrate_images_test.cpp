// `handeye calibrate --images`: a folder of rendered chessboard images with robot poses, as a
// user of ViSP's or easy_handeye's offline tools has them, calibrated end to end.

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "handeye/core/lie.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/pose_file.h"
#include "handeye/vision/renderer.h"
#include "support/matchers.h"
#include "support/run_handeye.h"
#include "support/temp_dir.h"
#include "vision/scene_fixtures.h"

namespace handeye::app {
namespace {

using Catch::Matchers::Contains;
using test::TempDir;
using vision::test::Deg;

// The camera of the images, written below as OpenCV YAML and as ViSP XML.
vision::CameraModel Camera() {
  vision::CameraModel c;
  c.fx = 610.0;
  c.fy = 608.0;
  c.cx = 322.0;
  c.cy = 238.0;
  c.distortion(0) = -0.05;  // k1 only: both formats carry it
  return c;
}

const Eigen::Isometry3d& TrueX() {
  static const Eigen::Isometry3d X = core::MakeIsometry(Eigen::Vector3d(0.1, -0.2, 1.4),
                                                        Eigen::Vector3d(0.04, -0.06, 0.05));
  return X;
}

// A folder of `n` rendered views of the board (T_cam_ref looking at its centre from varied
// angles) and the flange poses that put the camera there: T_base_ee = T_base_ref C^-1 X^-1.
struct ImageSet {
  std::vector<std::string> images;
  std::string robot;
};

// The target of the images: the default chessboard, or one 10 cm AprilTag (id 3) whose frame,
// at its centre, is the target frame.
vision::AprilTagBoard OneTag() {
  vision::AprilTagBoard board;
  vision::AprilTagBoardTag tag;
  tag.id = 3;
  tag.size_m = 0.1;
  board.tags.push_back(tag);
  return board;
}

// Four 6 cm tags (ids 10 to 13) in a square, 8 cm apart, the board frame at its centre: what
// the board file of the test below describes.
vision::AprilTagBoard FourTags() {
  vision::AprilTagBoard board;
  board.margin_m = 0.01;
  for (int k = 0; k < 4; ++k) {
    vision::AprilTagBoardTag tag;
    tag.id = 10 + k;
    tag.size_m = 0.06;
    tag.T_board_tag.translation() = Eigen::Vector3d(k % 2 == 0 ? -0.04 : 0.04, k < 2 ? -0.04 : 0.04, 0.0);
    board.tags.push_back(tag);
  }
  return board;
}

ImageSet WriteImageSet(const TempDir& dir, int n, bool stamped_names, bool apriltag = false,
                       const vision::AprilTagBoard& tags = OneTag()) {
  const vision::ChessboardTarget target;
  vision::Scene scene = vision::test::ChessboardScene(target);
  Eigen::Vector3d centre = vision::test::BoardCentre(target);
  if (apriltag) {
    const vision::AprilTagBoard& board = tags;
    scene.quads = {board.Quad(
        std::make_shared<vision::Texture>(vision::MakeAprilTagBoardTexture(board, 32)))};
    centre.setZero();
  }
  const vision::Renderer renderer(Camera(), vision::RenderOptions());
  const Eigen::Isometry3d T_base_ref =
      core::MakeIsometry(Eigen::Vector3d(0.2, 0.1, -0.3), Eigen::Vector3d(0.6, 0.0, 0.0));
  ImageSet set;
  std::vector<io::StampedPose> robot;
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * M_PI * i / n;
    const Eigen::Matrix3d R = vision::test::Tilt(Deg(25) * std::cos(a), Deg(25) * std::sin(a),
                                                 Deg(40) * std::sin(2 * a));
    const Eigen::Isometry3d T_cam_ref = vision::test::LookAt(centre, R, 0.45 + 0.05 * std::sin(a));
    const int64_t utime = 1'700'000'000'000'000 + int64_t{i} * 2'000'000;
    robot.push_back({utime, T_base_ref * T_cam_ref.inverse() * TrueX().inverse()});
    const vision::GrayImage image = renderer.Render(scene, T_cam_ref, 100 + i);
    const cv::Mat mat(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels.data()));
    const std::string name =
        stamped_names ? std::to_string(utime / 1000000) + "." + std::to_string(utime % 1000000) + ".png"
                      : "view_" + std::to_string(100 + i) + ".png";
    set.images.push_back(dir.Path("images/" + name));
    std::filesystem::create_directories(dir.Path("images"));
    REQUIRE(cv::imwrite(set.images.back(), mat));
  }
  set.robot = dir.Write("base_T_ee.tum", io::FormatTum(robot, "rendered views"));
  return set;
}

std::string OpenCvYaml(const vision::CameraModel& c) {
  return "%YAML:1.0\n---\nimage_width: " + std::to_string(c.width) +
         "\nimage_height: " + std::to_string(c.height) +
         "\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ " +
         std::to_string(c.fx) + ", 0., " + std::to_string(c.cx) + ", 0., " + std::to_string(c.fy) +
         ", " + std::to_string(c.cy) +
         ", 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n"
         "   dt: d\n   data: [ " + std::to_string(c.distortion(0)) + ", 0., 0., 0., 0. ]\n";
}

std::string VispXml(const vision::CameraModel& c) {
  return "<?xml version=\"1.0\"?>\n<root>\n  <camera>\n    <name>Camera</name>\n"
         "    <image_width>" + std::to_string(c.width) + "</image_width>\n    <image_height>" +
         std::to_string(c.height) + "</image_height>\n    <model>\n"
         "      <type>perspectiveProjWithoutDistortion</type>\n      <px>600</px>\n"
         "      <py>600</py>\n      <u0>320</u0>\n      <v0>240</v0>\n    </model>\n"
         "    <model>\n      <type>perspectiveProjWithDistortion</type>\n      <px>" +
         std::to_string(c.fx) + "</px>\n      <py>" + std::to_string(c.fy) + "</py>\n      <u0>" +
         std::to_string(c.cx) + "</u0>\n      <v0>" + std::to_string(c.cy) + "</v0>\n      <kud>" +
         std::to_string(c.distortion(0)) + "</kud>\n      <kdu>0.05</kdu>\n    </model>\n"
         "  </camera>\n</root>\n";
}

test::RunResult Handeye(const std::string& args) { return test::Run(HANDEYE_BINARY, args); }

void CheckNearTruth(const std::string& json_path) {
  const io::CalibrationReport r = io::ParseCalibrationJson(test::Slurp(json_path), json_path);
  CHECK(r.status == core::HandEyeSolution::Status::kFull);
  CHECK(core::RotationAngle(TrueX().linear().transpose() * r.X.linear()) < 0.1 * M_PI / 180.0);
  CHECK((TrueX().translation() - r.X.translation()).norm() < 1e-3);
}

TEST_CASE("calibrate --images: rendered views and robot poses, matched by index",
          "[images][calibrate]") {
  TempDir dir("calibrate_images");
  const ImageSet set = WriteImageSet(dir, 10, false);
  // An image that cannot be read and one without the board: named, counted, left out.
  std::ofstream(dir.Path("images/view_200_broken.png")) << "not a png";
  // Files beside the images that are not images are not counted.
  std::ofstream(dir.Path("images/README.txt")) << "calibration run of 2026-12-17";
  std::ofstream(dir.Path("images/camera.yaml")) << OpenCvYaml(Camera());
  const std::string yaml = dir.Write("camera.yaml", OpenCvYaml(Camera()));
  std::vector<io::StampedPose> robot = io::ReadPoseFile(set.robot, io::PoseFormat::kTum);
  robot.push_back(robot.back());
  robot.back().utime += 1000000;
  const std::string robot11 = dir.Write("robot11.tum", io::FormatTum(robot, "with the broken one"));
  const test::RunResult r =
      Handeye("calibrate --images " + dir.Path("images") + " --intrinsics " + yaml +
              " --target chessboard:9x6:0.03 --base-T-ee " + robot11 + " --output " +
              dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("view_200_broken.png: no usable target: cannot be read as an image"));
  CHECK_THAT(r.output, Contains("11 images, 1 without a usable target, 10 stations"));
  CheckNearTruth(dir.Path("cal.json"));

  SECTION("ViSP camera XML, a glob pattern, the same result") {
    const std::string xml = dir.Write("camera.xml", VispXml(Camera()));
    const test::RunResult v =
        Handeye("calibrate --images '" + dir.Path("images/view_1*.png") + "' --intrinsics " + xml +
                " --target chessboard:9x6:0.03 --base-T-ee " + set.robot + " --output " +
                dir.Path("visp.json"));
    INFO(v.output);
    REQUIRE(v.exit_code == 0);
    const io::CalibrationReport a =
        io::ParseCalibrationJson(test::Slurp(dir.Path("cal.json")), "cal.json");
    const io::CalibrationReport b =
        io::ParseCalibrationJson(test::Slurp(dir.Path("visp.json")), "visp.json");
    // The same intrinsics: the same result, within the refinement's stopping tolerance.
    CHECK_THAT(b.X, test::IsometryNear(a.X, 2e-5, 1e-5));
  }
  SECTION("a count mismatch, a bad target, missing intrinsics are refused with exit status 2") {
    const test::RunResult m = Handeye("calibrate --images " + dir.Path("images") +
                                      " --intrinsics " + yaml +
                                      " --target chessboard:9x6:0.03 --base-T-ee " + set.robot);
    CHECK(m.exit_code == 2);
    CHECK_THAT(m.output, Contains("11 images, but " + set.robot + " holds 10 robot poses"));
    const test::RunResult t = Handeye("calibrate --images " + dir.Path("images") +
                                      " --intrinsics " + yaml + " --target chessboard:9:0.03" +
                                      " --base-T-ee " + set.robot);
    CHECK(t.exit_code == 2);
    CHECK_THAT(t.output, Contains("--target 'chessboard:9:0.03'"));
    const test::RunResult i = Handeye("calibrate --images " + dir.Path("images") +
                                      " --target chessboard:9x6:0.03 --base-T-ee " + set.robot);
    CHECK(i.exit_code == 2);
    CHECK_THAT(i.output, Contains("--images needs --intrinsics"));
    const test::RunResult y = Handeye("calibrate --images " + dir.Path("images") +
                                      " --intrinsics " + dir.Write("bad.yaml", "%YAML:1.0\n---\nx: 1\n") +
                                      " --target chessboard:9x6:0.03 --base-T-ee " + robot11);
    CHECK(y.exit_code == 2);
    CHECK_THAT(y.output, Contains("bad.yaml: image_width and image_height are needed"));
  }
}

TEST_CASE("calibrate --images --match stamp pairs images with robot poses by the stamp in the name",
          "[images][calibrate]") {
  TempDir dir("calibrate_images_stamp");
  const ImageSet set = WriteImageSet(dir, 9, true);
  const std::string yaml = dir.Write("camera.yaml", OpenCvYaml(Camera()));
  const test::RunResult r =
      Handeye("calibrate --images " + dir.Path("images") + " --intrinsics " + yaml +
              " --target chessboard:9x6:0.03 --match stamp --base-T-ee " + set.robot +
              " --output " + dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CheckNearTruth(dir.Path("cal.json"));
}

TEST_CASE("calibrate --images with one AprilTag as the target", "[images][calibrate]") {
  TempDir dir("calibrate_images_tag");
  const ImageSet set = WriteImageSet(dir, 10, false, true);
  const std::string yaml = dir.Write("camera.yaml", OpenCvYaml(Camera()));
  const test::RunResult r =
      Handeye("calibrate --images " + dir.Path("images") + " --intrinsics " + yaml +
              " --target apriltag:36h11:0.1:3 --base-T-ee " + set.robot + " --output " +
              dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CheckNearTruth(dir.Path("cal.json"));
  // Another id is not the target: no image has it.
  const test::RunResult other =
      Handeye("calibrate --images " + dir.Path("images") + " --intrinsics " + yaml +
              " --target apriltag:36h11:0.1:4 --base-T-ee " + set.robot);
  CHECK(other.exit_code == 2);
  CHECK_THAT(other.output, Contains("10 images, 10 without a usable target, 0 stations"));
  CHECK(Handeye("calibrate --images " + dir.Path("images") + " --intrinsics " + yaml +
                " --target apriltag:25h9:0.1 --base-T-ee " + set.robot)
            .exit_code == 2);
}

TEST_CASE("calibrate --images with an AprilTag board file as the target", "[images][calibrate]") {
  TempDir dir("calibrate_images_board");
  const ImageSet set = WriteImageSet(dir, 10, false, true, FourTags());
  const std::string yaml = dir.Write("camera.yaml", OpenCvYaml(Camera()));
  const std::string board = dir.Write("board.yaml",
                                      "family: tag36h11\n"
                                      "margin_m: 0.01\n"
                                      "tags:\n"
                                      "  - {id: 10, size_m: 0.06, position_m: [-0.04, -0.04, 0], rpy_deg: [0, 0, 0]}\n"
                                      "  - {id: 11, size_m: 0.06, position_m: [0.04, -0.04, 0], rpy_deg: [0, 0, 0]}\n"
                                      "  - {id: 12, size_m: 0.06, position_m: [-0.04, 0.04, 0], rpy_deg: [0, 0, 0]}\n"
                                      "  - {id: 13, size_m: 0.06, position_m: [0.04, 0.04, 0], rpy_deg: [0, 0, 0]}\n");
  const std::string common = "calibrate --images " + dir.Path("images") + " --intrinsics " + yaml +
                             " --base-T-ee " + set.robot;
  const test::RunResult r =
      Handeye(common + " --target apriltag-board:" + board + " --output " + dir.Path("cal.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CheckNearTruth(dir.Path("cal.json"));

  // A bad board file is refused with its file, line and key.
  const std::string bad = dir.Write("bad.yaml",
                                    "family: tag36h11\n"
                                    "tags:\n"
                                    "  - {id: 10, size_m: 0.06, position_m: [0, 0], rpy_deg: [0, 0, 0]}\n"
                                    "  - {id: 999, size_m: 0.06, position_m: [0, 0, 0], rpy_deg: [0, 0, 0]}\n"
                                    "colour: red\n");
  const test::RunResult refused = Handeye(common + " --target apriltag-board:" + bad);
  INFO(refused.output);
  CHECK(refused.exit_code == 2);
  CHECK_THAT(refused.output, Contains(bad + ":3"));
  CHECK_THAT(refused.output, Contains("tags[0].position_m"));
  CHECK_THAT(refused.output, Contains(bad + ":4"));
  CHECK_THAT(refused.output, Contains("tags[1].id"));
  CHECK_THAT(refused.output, Contains("unknown key 'colour'"));
  const test::RunResult missing = Handeye(common + " --target apriltag-board:" + dir.Path("none.yaml"));
  CHECK(missing.exit_code == 2);
  CHECK_THAT(missing.output, Contains("cannot open AprilTag board file"));
  CHECK(Handeye(common + " --target apriltag-board:").exit_code == 2);
}

}  // namespace
}  // namespace handeye::app
