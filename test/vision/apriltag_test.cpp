// AprilTag boards: the board texture, and DetectAprilTagBoard on rendered boards of known pose.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/vision/apriltag_detector.h"
#include "handeye/vision/renderer.h"
#include "handeye/vision/scene.h"
#include "scene_fixtures.h"
#include "support/matchers.h"

namespace handeye::vision {
namespace {

using test::Deg;

// Pose accuracy at 640 x 480 and 0.5 m, and sub-pixel corners against the projected truth.
constexpr double kRotationTolRad = 0.1 * M_PI / 180.0;
constexpr double kTranslationTolM = 1e-3;
constexpr double kCornerMaxTolPx = 0.5;
constexpr double kCornerRmsTolPx = 0.25;

AprilTagBoardTag Tag(int id, double size_m, double x, double y, double yaw_rad = 0.0) {
  AprilTagBoardTag tag{id, size_m, Eigen::Isometry3d::Identity()};
  tag.T_board_tag.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  tag.T_board_tag.translation() = Eigen::Vector3d(x, y, 0.0);
  return tag;
}

// The board of config/scenarios/ur5e_apriltag.yaml: 4 tags of 0.08 m on 0.3 m.
AprilTagBoard FourTagBoard() {
  AprilTagBoard board;
  board.tags = {Tag(0, 0.08, -0.075, -0.075), Tag(1, 0.08, 0.075, -0.075),
                Tag(2, 0.08, -0.075, 0.075), Tag(3, 0.08, 0.075, 0.075)};
  board.margin_m = 0.015;
  return board;
}

Scene BoardScene(const AprilTagBoard& board) {
  Scene scene;
  scene.quads.push_back(board.Quad(std::make_shared<Texture>(MakeAprilTagBoardTexture(board, 32))));
  return scene;
}

// The renderer's settings of the synthetic scenarios (noise, a little defocus).
RenderOptions SynthOptions() {
  RenderOptions options;
  options.noise_sigma = 1.5;
  options.blur_sigma_px = 0.4;
  return options;
}

struct CornerErrors {
  double max_px = 0.0;
  double rms_px = 0.0;
};

CornerErrors CornerErrorsOf(const AprilTagBoardObservation& obs, const AprilTagBoard& board,
                            const CameraModel& camera, const Eigen::Isometry3d& T_cam_board) {
  CornerErrors e;
  double sum2 = 0.0;
  int n = 0;
  for (size_t t = 0; t < obs.tag_ids.size(); ++t) {
    const auto tag = std::find_if(board.tags.begin(), board.tags.end(),
                                  [&](const AprilTagBoardTag& b) { return b.id == obs.tag_ids[t]; });
    REQUIRE(tag != board.tags.end());
    const std::array<Eigen::Vector3d, 4> truth = tag->BoardCorners();
    for (int k = 0; k < 4; ++k) {
      const double d = (Project(camera, T_cam_board * truth[k]) - obs.corners[t][k]).norm();
      e.max_px = std::max(e.max_px, d);
      sum2 += d * d;
      ++n;
    }
  }
  e.rms_px = n > 0 ? std::sqrt(sum2 / n) : 0.0;
  return e;
}

TEST_CASE("AprilTagBoard validates its tags and spans their white borders plus the margin",
          "[apriltag]") {
  const AprilTagBoard board = FourTagBoard();
  REQUIRE_NOTHROW(board.Validate());
  const std::array<double, 4> e = board.Extent();
  CHECK(e[0] == Approx(-0.15));
  CHECK(e[1] == Approx(-0.15));
  CHECK(e[2] == Approx(0.15));
  CHECK(e[3] == Approx(0.15));
  const Texture texture = MakeAprilTagBoardTexture(board, 32);
  CHECK(texture.image.width == 960);  // 0.3 m at 0.08 / 8 / 32 m a texel
  CHECK(texture.image.height == 960);

  AprilTagBoard bad = board;
  bad.tags[1].id = 0;                      // repeated
  bad.tags[2].size_m = -1.0;               // not positive
  bad.tags[3].T_board_tag.translation().z() = 0.01;  // off the plane
  bad.margin_m = -0.1;
  try {
    bad.Validate();
    FAIL("no exception");
  } catch (const std::invalid_argument& error) {
    const std::string what = error.what();
    CHECK_THAT(what, Catch::Contains("tags[1] (id 0): id repeats tags[0]"));
    CHECK_THAT(what, Catch::Contains("tags[2] (id 2): size_m"));
    CHECK_THAT(what, Catch::Contains("tags[3] (id 3): off the board plane"));
    CHECK_THAT(what, Catch::Contains("margin_m"));
  }
  AprilTagBoard crowded;
  crowded.tags = {Tag(5, 0.08, 0.0, 0.0), Tag(6, 0.08, 0.09, 0.0)};  // 1 cm of white between
  CHECK_THROWS_WITH(crowded.Validate(), Catch::Contains("overlaps"));
  AprilTagBoard tilted;
  tilted.tags = {Tag(5, 0.08, 0.0, 0.0)};
  tilted.tags[0].T_board_tag.linear() =
      Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()).toRotationMatrix();
  CHECK_THROWS_WITH(tilted.Validate(), Catch::Contains("off the board plane"));
  CHECK_THROWS_WITH(AprilTagBoard().Validate(), Catch::Contains("no tags"));
  AprilTagBoard foreign;
  foreign.tags = {Tag(587, 0.08, 0.0, 0.0)};
  CHECK_THROWS_WITH(foreign.Validate(), Catch::Contains("id outside tag36h11"));
}

TEST_CASE("A rendered AprilTag board is found at its true pose with sub-pixel corners",
          "[apriltag]") {
  const AprilTagBoard board = FourTagBoard();
  const Scene scene = BoardScene(board);
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, SynthOptions());
  struct View {
    double tilt_x_deg, tilt_y_deg, roll_deg;
    Eigen::Vector2d offset_m;
  };
  const View view = GENERATE(View{0, 0, 0, {0, 0}}, View{20, -15, 10, {0.02, -0.01}},
                             View{-30, 10, 100, {-0.03, 0.02}}, View{10, 35, -60, {0.0, 0.03}},
                             View{0, -25, 180, {0.04, 0.0}});
  const Eigen::Isometry3d T_cam_board =
      test::LookAt(Eigen::Vector3d::Zero(),
                   test::Tilt(Deg(view.tilt_x_deg), Deg(view.tilt_y_deg), Deg(view.roll_deg)), 0.5,
                   view.offset_m);
  const GrayImage image = renderer.Render(scene, T_cam_board, 11);
  const AprilTagBoardObservation obs = DetectAprilTagBoard(image, board, camera);
  INFO("view " << view.tilt_x_deg << " " << view.tilt_y_deg << " " << view.roll_deg << ": "
               << obs.message);
  REQUIRE(obs.found);
  CHECK(obs.tags_used == 4);
  CHECK(obs.tag_ids == std::vector<int>{0, 1, 2, 3});
  CHECK_FALSE(obs.ambiguous);
  CHECK(obs.ambiguity_ratio == 0.0);
  CHECK_THAT(obs.T_cam_board, handeye::test::IsometryNear(T_cam_board, kRotationTolRad, kTranslationTolM));
  const CornerErrors e = CornerErrorsOf(obs, board, camera, T_cam_board);
  const double rotation_deg =
      Eigen::AngleAxisd(obs.T_cam_board.linear() * T_cam_board.linear().transpose()).angle() * 180 / M_PI;
  const double translation_mm = 1e3 * (obs.T_cam_board.translation() - T_cam_board.translation()).norm();
  std::printf("apriltag board view (%g, %g, %g) deg: pose error %.4f deg %.3f mm, corners rms "
              "%.3f px max %.3f px, reprojection rms %.3f px\n",
              view.tilt_x_deg, view.tilt_y_deg, view.roll_deg, rotation_deg, translation_mm,
              e.rms_px, e.max_px, obs.reprojection_rms_px);
  CHECK(e.max_px <= kCornerMaxTolPx);
  CHECK(e.rms_px <= kCornerRmsTolPx);
  CHECK(obs.reprojection_rms_px <= kCornerRmsTolPx);
}

// The figures of the README: pose and corner errors over views and noise seeds. Hidden; run
// with handeye_vision_tests "[apriltag_accuracy]".
TEST_CASE("AprilTag board accuracy over views and noise seeds", "[.][apriltag_accuracy]") {
  const AprilTagBoard board = FourTagBoard();
  const Scene scene = BoardScene(board);
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, SynthOptions());
  std::vector<double> rot_deg, trans_mm, corner_px;
  double worst_rot = 0.0, worst_trans = 0.0;
  for (int seed = 1; seed <= 20; ++seed) {
    uint64_t state = 1000 + seed;
    auto uniform = [&state] {
      state = state * 6364136223846793005ULL + 1442695040888963407ULL;
      return static_cast<double>(state >> 11) / 9007199254740992.0;
    };
    for (int v = 0; v < 5; ++v) {
      const Eigen::Isometry3d T = test::LookAt(
          Eigen::Vector3d::Zero(),
          test::Tilt(Deg(-35 + 70 * uniform()), Deg(-35 + 70 * uniform()), Deg(360 * uniform())),
          0.5, {0.06 * uniform() - 0.03, 0.06 * uniform() - 0.03});
      const AprilTagBoardObservation obs =
          DetectAprilTagBoard(renderer.Render(scene, T, 100 * seed + v), board, camera);
      REQUIRE(obs.found);
      const double r = Eigen::AngleAxisd(obs.T_cam_board.linear() * T.linear().transpose()).angle() * 180 / M_PI;
      const double t = 1e3 * (obs.T_cam_board.translation() - T.translation()).norm();
      rot_deg.push_back(r);
      trans_mm.push_back(t);
      corner_px.push_back(CornerErrorsOf(obs, board, camera, T).rms_px);
      worst_rot = std::max(worst_rot, r);
      worst_trans = std::max(worst_trans, t);
    }
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  std::printf("apriltag board, %zu views at 0.5 m: rotation error median %.4f max %.4f deg, "
              "translation median %.3f max %.3f mm, corner rms median %.3f px\n",
              rot_deg.size(), median(rot_deg), worst_rot, median(trans_mm), worst_trans,
              median(corner_px));
  CHECK(worst_rot < 0.1);
  CHECK(worst_trans < 1.0);
}

TEST_CASE("A single-tag board flags its planar ambiguity; a partly seen board uses what it sees",
          "[apriltag]") {
  AprilTagBoard single;
  single.tags = {Tag(42, 0.08, 0.0, 0.0)};
  const Scene scene = BoardScene(single);
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, SynthOptions());
  SECTION("small (17 px) and far, tilted 3 degrees one way or the other looks alike: ambiguous") {
    const Eigen::Isometry3d T = test::LookAt(Eigen::Vector3d::Zero(), test::Tilt(Deg(3), 0, Deg(20)), 3.0);
    const AprilTagBoardObservation obs = DetectAprilTagBoard(renderer.Render(scene, T, 5), single, camera);
    INFO(obs.message);
    REQUIRE(obs.found);
    CHECK(obs.tags_used == 1);
    std::printf("single tag tilted 3 deg at 3 m: ambiguity ratio %.3f\n", obs.ambiguity_ratio);
    CHECK(obs.ambiguity_ratio >= 1.0);
    CHECK(obs.ambiguous);
  }
  SECTION("strongly tilted and near, the wrong solution is far off: not ambiguous") {
    const Eigen::Isometry3d T =
        test::LookAt(Eigen::Vector3d::Zero(), test::Tilt(Deg(45), Deg(-20), Deg(30)), 0.3);
    const AprilTagBoardObservation obs = DetectAprilTagBoard(renderer.Render(scene, T, 6), single, camera);
    INFO(obs.message);
    REQUIRE(obs.found);
    std::printf("single tag tilted 45 deg at 0.3 m: ambiguity ratio %.3f\n", obs.ambiguity_ratio);
    CHECK(obs.ambiguity_ratio >= kAprilTagAmbiguityRatio);
    CHECK_FALSE(obs.ambiguous);
    CHECK_THAT(obs.T_cam_board, handeye::test::IsometryNear(T, 0.2 * M_PI / 180.0, 2e-3));
  }
  SECTION("a four-tag board with two tags out of the image uses the other two") {
    const AprilTagBoard board = FourTagBoard();
    const Eigen::Isometry3d T = test::LookAt(Eigen::Vector3d::Zero(), test::Tilt(Deg(10), 0, 0), 0.4,
                                             {0.2, 0.0});
    const AprilTagBoardObservation obs =
        DetectAprilTagBoard(Renderer(camera, SynthOptions()).Render(BoardScene(board), T, 7), board, camera);
    INFO(obs.message);
    REQUIRE(obs.found);
    CHECK(obs.tag_ids == std::vector<int>{0, 2});
    CHECK_FALSE(obs.ambiguous);
    CHECK_THAT(obs.T_cam_board, handeye::test::IsometryNear(T, 0.2 * M_PI / 180.0, 2e-3));
  }
}

TEST_CASE("DetectAprilTagBoard reports a board it cannot see and refuses a foreign image",
          "[apriltag]") {
  const AprilTagBoard board = FourTagBoard();
  const CameraModel camera = test::DistortedCamera();
  GrayImage blank;
  blank.width = camera.width;
  blank.height = camera.height;
  blank.pixels.assign(static_cast<size_t>(blank.width) * blank.height, 128);
  const AprilTagBoardObservation obs = DetectAprilTagBoard(blank, board, camera);
  CHECK_FALSE(obs.found);
  CHECK_THAT(obs.message, Catch::Contains("none of the board's 4 tags found"));
  // Tags of another board are not this board's.
  AprilTagBoard other = board;
  for (AprilTagBoardTag& tag : other.tags) tag.id += 100;
  const GrayImage image = Renderer(camera, SynthOptions())
                              .Render(BoardScene(other), test::LookAt({0, 0, 0}, Eigen::Matrix3d::Identity(), 0.5), 1);
  const AprilTagBoardObservation foreign = DetectAprilTagBoard(image, board, camera);
  CHECK_FALSE(foreign.found);
  CHECK_THAT(foreign.message, Catch::Contains("(4 tag36h11 tags in the image)"));
  GrayImage small = blank;
  small.width = 320;
  CHECK_THROWS_WITH(DetectAprilTagBoard(small, board, camera),
                    Catch::Contains("DetectAprilTagBoard: image 320 x 480"));
}

}  // namespace
}  // namespace handeye::vision
