#include "handeye/io/scenario_file.h"

#include <string>

#include <catch2/catch.hpp>

#include "support/matchers.h"
#include "support/temp_dir.h"

namespace handeye::io {
namespace {

using Catch::Matchers::Contains;

// Degrees in the file are converted once; far above double rounding.
constexpr double kParseTol = 1e-12;

const char* kMinimal = R"(seed: 3
setup: eye-to-hand
hand_eye: {translation_m: [0.1, 0.2, 0.3], rpy_deg: [0, 0, 90]}
robot:
  dh:
    convention: modified
    joints:
      - {name: j1, d_m: 0.3, lower: -170, upper: 170}
      - {name: j2, alpha_deg: -90}
      - {name: j3, type: prismatic, lower: 0.0, upper: 0.4}
  tool: {translation_m: [0, 0, 0.1]}
camera: {fx: 500, fy: 510, cx: 320, cy: 240, format: gray}
scene:
  chessboards: [{inner_cols: 7, inner_rows: 4, square_m: 0.02}]
  boxes: [{size_m: [0.1, 0.2, 0.3], texture_seed: 5, pose: {translation_m: [0, 0, 0.2]}}]
trajectory:
  home_deg: [0, 10, 0.2]
  preset: pure_rotation
)";

// The problems of a scenario text, as ParseScenario reports them.
std::string Problems(const std::string& text) {
  try {
    ParseScenario(text, "/cfg/s.yaml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// kMinimal with the line starting with `prefix` replaced by `replacement` (several lines
// allowed).
std::string With(const std::string& prefix, const std::string& replacement) {
  std::string text = kMinimal;
  const size_t at = text.find(prefix);
  REQUIRE(at != std::string::npos);
  const size_t end = text.find('\n', at);
  return text.replace(at, end - at, replacement);
}

// kMinimal with the lines from the one starting with `from` up to (not including) the one
// starting with `to` replaced by `replacement`.
std::string WithBlock(const std::string& from, const std::string& to,
                      const std::string& replacement) {
  std::string text = kMinimal;
  const size_t a = text.find(from);
  const size_t b = text.find(to, a);
  REQUIRE((a != std::string::npos && b != std::string::npos));
  return text.replace(a, b - a, replacement);
}

TEST_CASE("a scenario is read with units converted and defaults kept", "[scenario]") {
  const Scenario s = ParseScenario(kMinimal, "/cfg/s.yaml");
  CHECK(s.seed == 3);
  CHECK(s.setup == core::Setup::kEyeToHand);
  CHECK_THAT(s.X.translation(), test::IsMatrixNear(Eigen::Vector3d(0.1, 0.2, 0.3), kParseTol));
  CHECK_THAT(s.X.linear(), test::IsMatrixNear(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())
                                                  .toRotationMatrix(), kParseTol));
  REQUIRE(s.robot.dh.joints.size() == 3);
  CHECK(s.robot.dh.convention == robot::DhConvention::kModified);
  CHECK(s.robot.dh.joints[0].upper == Approx(170.0 * M_PI / 180.0));
  CHECK(s.robot.dh.joints[1].alpha_rad == Approx(-M_PI / 2));
  CHECK(s.robot.dh.joints[2].type == robot::JointType::kPrismatic);
  CHECK(s.robot.dh.joints[2].upper == Approx(0.4));  // metres: no degree conversion
  CHECK(s.robot.T_flange_tool.translation().z() == Approx(0.1));
  CHECK(s.camera.model.fy == 510.0);
  CHECK(s.camera.model.width == 640);  // default
  CHECK(s.camera.format == vision::PixelFormat::kGray);
  CHECK(s.camera.frame_rate_hz == 30.0);
  CHECK(s.joint_states.rate_hz == 250.0);
  REQUIRE(s.scene.chessboards.size() == 1);
  CHECK(s.scene.chessboards[0].target.inner_cols == 7);
  REQUIRE(s.scene.objects.size() == 1);
  CHECK(s.scene.objects[0].is_box);
  CHECK(s.scene.objects[0].T_ref_object.translation().z() == Approx(0.2));
  CHECK_FALSE(s.scene.has_pose);
  CHECK(s.trajectory.preset == MotionPreset::kPureRotation);
  CHECK(s.text == kMinimal);
  // Joint values stay as written until the robot's joint types are known.
  CHECK(s.trajectory.home[1] == 10.0);
  Scenario resolved = s;
  ResolveTrajectory(BuildChain(s.robot), &resolved);
  CHECK(resolved.trajectory.home[1] == Approx(10.0 * M_PI / 180.0));
  CHECK(resolved.trajectory.home[2] == 0.2);  // prismatic: metres, not degrees
}

// The problems ResolveTrajectory finds in a scenario text that parses.
std::string ResolveProblems(const std::string& text) {
  Scenario s = ParseScenario(text, "/cfg/s.yaml");
  try {
    ResolveTrajectory(BuildChain(s.robot), &s);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST_CASE("joint values are checked against the robot", "[scenario]") {
  SECTION("home with the wrong joint count") {
    CHECK_THAT(ResolveProblems(With("  home_deg:", "  home_deg: [0, 10]")),
               Contains("/cfg/s.yaml:17: 'trajectory.home' has 2 joints but the robot has 3"));
  }
  SECTION("home beyond a limit, in the file's unit") {
    CHECK_THAT(ResolveProblems(With("  home_deg:", "  home_deg: [175, 10, 0.2]")),
               Contains(":17: 'trajectory.home' joint j1 = 175 is outside its limits [-170, 170]"));
  }
  SECTION("a prismatic joint beyond its limit") {
    CHECK_THAT(ResolveProblems(With("  home_deg:", "  home_deg: [0, 10, 0.5]")),
               Contains("joint j3 = 0.5 is outside its limits [0, 0.4]"));
  }
  SECTION("waypoints of the wrong size, each named") {
    const std::string p = ResolveProblems(With("  preset:", "  preset: none\n  waypoints:\n"
                                                             "    - {q_deg: [0, 0, 0], dwell_s: 1}\n"
                                                             "    - {q: [0, 0], move_s: 2}"));
    CHECK_THAT(p, Contains(":21: 'trajectory.waypoints[1]' has 2 joints but the robot has 3"));
  }
}

TEST_CASE("a URDF path is resolved against the scenario's folder", "[scenario]") {
  const Scenario s = ParseScenario(
      WithBlock("  dh:", "  tool:",
                "  urdf: {file: ../robots/panda.urdf, base_link: panda_link0, tip_link: panda_link8}\n"),
      "/cfg/scenarios/s.yaml");
  CHECK(s.robot.source == RobotConfig::Source::kUrdf);
  CHECK(s.robot.urdf_path == "/cfg/robots/panda.urdf");
  CHECK(s.robot.base_link == "panda_link0");
}

TEST_CASE("scenario problems name the key and its line", "[scenario]") {
  SECTION("unknown key, with the keys that are allowed") {
    const std::string p = Problems(With("camera:", "camera: {fx: 500, fy: 510, cx: 320, cy: 240, fz: 3}"));
    CHECK_THAT(p, Contains("/cfg/s.yaml:12: unknown key 'camera.fz'"));
    CHECK_THAT(p, Contains("expected one of: width, height"));
  }
  SECTION("missing required key") {
    CHECK_THAT(Problems(With("camera:", "camera: {fx: 500, cx: 320, cy: 240}")),
               Contains(":12: missing key 'camera.fy'"));
  }
  SECTION("wrong type") {
    CHECK_THAT(Problems(With("seed:", "seed: many")), Contains(":1: 'seed' = 'many' is not an integer"));
  }
  SECTION("not finite") {
    CHECK_THAT(Problems(With("camera:", "camera: {fx: .nan, fy: 510, cx: 320, cy: 240}")),
               Contains(":12: 'camera.fx' = .nan is not a finite number"));
  }
  SECTION("out of range") {
    CHECK_THAT(Problems(With("camera:", "camera: {fx: 500, fy: 510, cx: 320, cy: 240, frame_rate_hz: 0}")),
               Contains("'camera.frame_rate_hz' = 0 is outside"));
  }
  SECTION("bad choice") {
    CHECK_THAT(Problems(With("setup:", "setup: eye-on-hand")),
               Contains(":2: 'setup' = 'eye-on-hand' is not one of: eye-in-hand, eye-to-hand"));
  }
  SECTION("wrong vector length") {
    CHECK_THAT(Problems(With("hand_eye:", "hand_eye: {translation_m: [0.1, 0.2]}")),
               Contains(":3: 'hand_eye.translation_m' must be a list of 3 numbers"));
  }
  SECTION("quaternion not unit") {
    CHECK_THAT(Problems(With("hand_eye:", "hand_eye: {quaternion_wxyz: [1, 1, 0, 0]}")),
               Contains("'hand_eye.quaternion_wxyz' has norm"));
  }
  SECTION("a symmetric chessboard") {
    CHECK_THAT(Problems(With("  chessboards:", "  chessboards: [{inner_cols: 6, inner_rows: 4, square_m: 0.02}]")),
               Contains(":14: 'scene.chessboards[0]': "));
  }
  SECTION("limits the wrong way round") {
    CHECK_THAT(Problems(With("      - {name: j1", "      - {name: j1, lower: 10, upper: -10}")),
               Contains(":8: 'robot.dh.joints[0]': lower limit above upper limit"));
  }
  SECTION("waypoints without preset none") {
    CHECK_THAT(Problems(std::string(kMinimal) + "  waypoints: [{q_deg: [0, 0, 0]}]\n"),
               Contains(":19: 'trajectory.waypoints' is only used with preset none"));
  }
  SECTION("several problems at once") {
    const std::string p = Problems(With("seed:", "seed: -1\nbogus: 2"));
    CHECK_THAT(p, Contains("'seed' = -1 is outside"));
    CHECK_THAT(p, Contains(":2: unknown key 'bogus'"));
  }
  SECTION("a duplicated key") {
    CHECK_THAT(Problems(With("seed:", "seed: 3\nseed: 4")), Contains(":2: duplicate key 'seed' (first on line 1)"));
  }
  SECTION("an axis that is not a direction") {
    CHECK_THAT(Problems(std::string(kMinimal) + "  axis: [0, 0, 1.0e200]\n"),
               Contains("'trajectory.axis' must be a non-zero finite direction"));
  }
  SECTION("problems come in line order") {
    const std::string p = Problems(With("seed:", "seed: x") + "bogus: 1\n");
    CHECK(p.find(":1:") < p.find(":19:"));
  }
  SECTION("malformed YAML") {
    CHECK_THAT(Problems("seed: [1, 2\nsetup: x\n"), Contains("/cfg/s.yaml:"));
    CHECK_THAT(Problems("seed: [1, 2\nsetup: x\n"), Contains("malformed YAML"));
  }
  SECTION("not a map") {
    CHECK_THAT(Problems("- 1\n- 2\n"), Contains("must be a YAML map"));
  }
  SECTION("an empty scene") {
    CHECK_THAT(Problems(WithBlock("scene:", "trajectory:", "scene: {view_distance_m: 0.5}\n")),
               Contains(":13: 'scene' has nothing to see"));
  }
}

TEST_CASE("an AprilTag board is read with its tags' poses, and its problems are named",
          "[scenario]") {
  const std::string board = R"(scene:
  apriltag_boards:
    - family: tag36h11
      margin_m: 0.02
      pose: {translation_m: [0, 0, 0.5]}
      tags:
        - {id: 7, size_m: 0.05, position_m: [-0.07, 0, 0], rpy_deg: [0, 0, 90]}
        - {id: 9, size_m: 0.04}
)";
  SECTION("the keys and the units") {
    const Scenario s = ParseScenario(WithBlock("scene:", "trajectory:", board), "/cfg/s.yaml");
    REQUIRE(s.scene.apriltag_boards.size() == 1);
    REQUIRE(s.scene.chessboards.empty());
    const AprilTagBoardPlacement& b = s.scene.apriltag_boards[0];
    CHECK(b.board.family == vision::AprilTagFamily::kTag36h11);
    CHECK(b.board.margin_m == 0.02);
    CHECK(b.T_ref_board.translation().isApprox(Eigen::Vector3d(0, 0, 0.5)));
    REQUIRE(b.board.tags.size() == 2);
    CHECK(b.board.tags[0].id == 7);
    CHECK(b.board.tags[0].size_m == 0.05);
    CHECK(b.board.tags[0].T_board_tag.translation().isApprox(Eigen::Vector3d(-0.07, 0, 0)));
    CHECK((b.board.tags[0].T_board_tag.linear() * Eigen::Vector3d::UnitX())
              .isApprox(Eigen::Vector3d::UnitY(), kParseTol));
    CHECK(b.board.tags[1].T_board_tag.isApprox(Eigen::Isometry3d::Identity()));
  }
  SECTION("every problem with its line and key") {
    std::string bad = board;
    bad.replace(bad.find("family: tag36h11"), 16, "family: tag25h9");
    bad.replace(bad.find("{id: 9, size_m: 0.04}"), 21, "{id: 600, size_m: 0.04, colour: red}");
    const std::string p = Problems(WithBlock("scene:", "trajectory:", bad));
    CHECK_THAT(p, Contains(":15: 'scene.apriltag_boards[0].family' = 'tag25h9' is not one of: tag36h11"));
    CHECK_THAT(p, Contains(":20: 'scene.apriltag_boards[0].tags[1].id' = 600 is outside [0, 586]"));
    CHECK_THAT(p, Contains(":20: unknown key 'scene.apriltag_boards[0].tags[1].colour'"));
  }
  SECTION("a board the vision types refuse: tags off the plane or crowded") {
    std::string bad = board;
    bad.replace(bad.find("{id: 9, size_m: 0.04}"), 21,
                "{id: 9, size_m: 0.04, position_m: [-0.04, 0, 0.01]}");
    const std::string p = Problems(WithBlock("scene:", "trajectory:", bad));
    CHECK_THAT(p, Contains(":15: 'scene.apriltag_boards[0]': AprilTagBoard: tags[1] (id 9): off the board plane"));
    std::string crowded = board;
    crowded.replace(crowded.find("{id: 9, size_m: 0.04}"), 21,
                    "{id: 9, size_m: 0.04, position_m: [-0.02, 0, 0]}");
    CHECK_THAT(Problems(WithBlock("scene:", "trajectory:", crowded)), Contains("overlaps"));
  }
  SECTION("no tags") {
    const std::string p = Problems(WithBlock("scene:", "trajectory:",
                                             "scene:\n  apriltag_boards: [{family: tag36h11, tags: []}]\n"));
    CHECK_THAT(p, Contains(":14: 'scene.apriltag_boards[0].tags' must be a non-empty list"));
  }
}

TEST_CASE("the daemon's tracking keys are read, and their problems named", "[scenario]") {
  const Scenario s = ParseScenario(std::string(kMinimal) +
                                       "daemon:\n  track_target: true\n  target_still_px: 0.5\n"
                                       "  redetect_every_frames: 5\n  track_window_px: 15\n"
                                       "  track_pyramid_levels: 2\n  track_min_points_fraction: 0.8\n",
                                   "/cfg/s.yaml");
  CHECK(s.daemon.track_target);
  CHECK(s.daemon.target_still_px == 0.5);
  CHECK(s.daemon.redetect_every_frames == 5);
  CHECK(s.daemon.track_window_px == 15);
  CHECK(s.daemon.track_pyramid_levels == 2);
  CHECK(s.daemon.track_min_points_fraction == 0.8);
  CHECK_FALSE(ParseScenario(kMinimal, "/cfg/s.yaml").daemon.track_target);

  const std::string p = Problems(std::string(kMinimal) +
                                 "daemon:\n  track_target: maybe\n  target_still_px: 0\n"
                                 "  redetect_every_frames: 0\n  track_window_px: 2\n"
                                 "  track_pyramid_levels: 9\n  track_min_points_fraction: 1.5\n");
  CHECK_THAT(p, Contains("/cfg/s.yaml:20: 'daemon.track_target' = 'maybe'"));
  CHECK_THAT(p, Contains("/cfg/s.yaml:21: 'daemon.target_still_px' = 0 is outside"));
  CHECK_THAT(p, Contains("/cfg/s.yaml:22: 'daemon.redetect_every_frames' = 0 is outside"));
  CHECK_THAT(p, Contains("/cfg/s.yaml:23: 'daemon.track_window_px' = 2 is outside"));
  CHECK_THAT(p, Contains("/cfg/s.yaml:24: 'daemon.track_pyramid_levels' = 9 is outside"));
  CHECK_THAT(p, Contains("/cfg/s.yaml:25: 'daemon.track_min_points_fraction' = 1.5 is outside"));
}

TEST_CASE("the point tracker's keys are read, and their problems named", "[scenario]") {
  const Scenario s = ParseScenario(std::string(kMinimal) +
                                       "daemon:\n  points_window_px: 15\n  points_coarse_window_px: 7\n"
                                       "  points_min_corner_strength: 8.5\n  points_max_parallax_px: 0.6\n",
                                   "/cfg/s.yaml");
  CHECK(s.daemon.points_window_px == 15);
  CHECK(s.daemon.points_coarse_window_px == 7);
  CHECK(s.daemon.points_min_corner_strength == 8.5);
  CHECK(ParseScenario(kMinimal, "/cfg/s.yaml").daemon.points_min_corner_strength == 3.0);
  CHECK(s.daemon.points_max_parallax_px == 0.6);
  CHECK(ParseScenario(kMinimal, "/cfg/s.yaml").daemon.points_max_parallax_px == 0.3);

  const std::string p = Problems(std::string(kMinimal) +
                                 "daemon:\n  points_window_px: 2\n  points_min_corner_strength: -1\n"
                                 "  points_max_parallax_px: -0.1\n");
  CHECK_THAT(p, Contains("/cfg/s.yaml:20: 'daemon.points_window_px' = 2 is outside"));
  CHECK_THAT(p, Contains("/cfg/s.yaml:21: 'daemon.points_min_corner_strength' = -1 is outside"));
  CHECK_THAT(p, Contains("/cfg/s.yaml:22: 'daemon.points_max_parallax_px' = -0.1 is outside"));
}

TEST_CASE("the daemon's background CPU share and targetless station minimum are read and bounded",
          "[scenario]") {
  CHECK(ParseScenario(kMinimal, "/cfg/s.yaml").daemon.background_cpu_fraction == 0.1);
  CHECK(ParseScenario(kMinimal, "/cfg/s.yaml").daemon.targetless_min_stations == 30);
  CHECK(ParseScenario(std::string(kMinimal) + "daemon:\n  targetless_min_stations: 0\n", "/cfg/s.yaml")
            .daemon.targetless_min_stations == 0);
  CHECK_THAT(Problems(std::string(kMinimal) + "daemon:\n  targetless_min_stations: -2\n"),
             Contains("/cfg/s.yaml:20: 'daemon.targetless_min_stations' = -2 is outside"));
  CHECK(ParseScenario(std::string(kMinimal) + "daemon:\n  max_stations: 12\n", "/cfg/s.yaml")
            .daemon.targetless_min_stations == 12);
  CHECK_THAT(Problems(std::string(kMinimal) + "daemon:\n  max_stations: 12\n  targetless_min_stations: 20\n"),
             Contains("/cfg/s.yaml:21: 'daemon.targetless_min_stations' (20) must not exceed 'daemon.max_stations' (12)"));
  CHECK(ParseScenario(std::string(kMinimal) + "daemon:\n  background_cpu_fraction: 0.25\n", "/cfg/s.yaml")
            .daemon.background_cpu_fraction == 0.25);
  CHECK_THAT(Problems(std::string(kMinimal) + "daemon:\n  background_cpu_fraction: 0\n"),
             Contains("/cfg/s.yaml:20: 'daemon.background_cpu_fraction' = 0 is outside"));
  CHECK_THAT(Problems(std::string(kMinimal) + "daemon:\n  background_cpu_fraction: 1.5\n"),
             Contains("/cfg/s.yaml:20: 'daemon.background_cpu_fraction' = 1.5 is outside"));
}

TEST_CASE("an unreadable scenario file is named", "[scenario]") {
  test::TempDir dir("scenario");
  try {
    ReadScenarioFile(dir.Path("missing.yaml"));
    FAIL("no error");
  } catch (const InputError& e) {
    CHECK_THAT(e.what(), Contains("missing.yaml: cannot open scenario file"));
  }
}

TEST_CASE("the example scenarios parse and their robots build", "[scenario]") {
  for (const char* name : {"ur5e_chessboard.yaml", "ur5e_general.yaml", "ur5e_pure_rotation.yaml",
                           "ur5e_pure_translation.yaml", "ur5e_single_axis.yaml",
                           "panda_eye_to_hand.yaml", "ur5e_targetless.yaml",
                           "ur5e_apriltag.yaml"}) {
    INFO(name);
    const Scenario s = ReadScenarioFile(std::string(HANDEYE_SOURCE_DIR) + "/config/scenarios/" + name);
    const robot::SerialChain chain = BuildChain(s.robot);
    CHECK(chain.JointCount() == s.trajectory.home.size());
  }
}

}  // namespace
}  // namespace handeye::io
