#include "handeye/vision/corner_tracker.h"

#include <cmath>
#include <stdexcept>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/vision/apriltag_detector.h"
#include "handeye/vision/renderer.h"
#include "handeye/vision/target_detector.h"
#include "scene_fixtures.h"
#include "support/matchers.h"

namespace handeye::vision {
namespace {

using handeye::test::IsometryNear;
using test::Deg;

// Chessboard corners (X-shaped, so the translation-only Lucas-Kanade window is unbiased as
// the board turns) drift by a random walk on rendered images with 2 grey levels of noise:
// 0.13 px at most after 30 frames over the seeds here. A tracker that lost a corner's
// identity would be a square (tens of pixels) off.
constexpr double kTrackTolPx = 0.25;
// An AprilTag's corners are L-shaped: as the tag turns in the image the window's content
// turns with it and the tracked point creeps, about 0.05 px per frame at 0.3 degrees per
// frame (0.5 px after 9 frames here). The reprojection gate ends such a track.
constexpr double kTagTrackTolPx = 0.75;
// The measured motion between frames against the true motion of the projected corners
// (within 0.01 px here).
constexpr double kMotionTolPx = 0.05;
// The pose of the tracked points: as a detection of corners with that error at 0.5 m.
constexpr double kRotTolRad = 0.2 * M_PI / 180.0;
constexpr double kTransTolM = 2e-3;
constexpr double kGatePx = 2.0;
constexpr int kFrames = 30;

// The board drifting sideways and turning: about 2 px of image motion per frame at 0.5 m.
Eigen::Isometry3d MovingPose(const Eigen::Vector3d& centre, int frame) {
  return test::LookAt(centre, test::Tilt(Deg(10.0), Deg(20.0 + 0.2 * frame), Deg(5.0 + 0.3 * frame)),
                      0.5, Eigen::Vector2d(-0.02 + 0.0015 * frame, 0.001 * frame));
}

double RmsDistance(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b) {
  double sum2 = 0.0;
  for (size_t k = 0; k < a.size(); ++k) sum2 += (a[k] - b[k]).squaredNorm();
  return std::sqrt(sum2 / static_cast<double>(a.size()));
}

TEST_CASE("CornerTracker follows a rendered moving chessboard with every corner in place",
          "[corner_tracker]") {
  const uint64_t seed = GENERATE(range(1, 4));
  const ChessboardTarget target;
  const Scene scene = test::ChessboardScene(target);
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, RenderOptions());
  const std::vector<Eigen::Vector3d> object = target.InnerCorners();
  auto truth = [&](int frame) {
    std::vector<Eigen::Vector2d> pixels;
    for (const Eigen::Vector3d& p : object) {
      pixels.push_back(Project(camera, MovingPose(test::BoardCentre(target), frame) * p));
    }
    return pixels;
  };
  const GrayImage first =
      renderer.Render(scene, MovingPose(test::BoardCentre(target), 0), seed * 1000);
  const TargetObservation detected = DetectChessboard(first, target, camera);
  REQUIRE(detected.found);

  CornerTracker tracker(camera, kGatePx, CornerTrackerOptions());
  tracker.Start(first, object, detected.corners);
  REQUIRE(tracker.tracking());
  for (int frame = 1; frame < kFrames; ++frame) {
    INFO("seed " << seed << ", frame " << frame);
    const Eigen::Isometry3d T_cam_ref = MovingPose(test::BoardCentre(target), frame);
    const TrackedPose t = tracker.Track(renderer.Render(scene, T_cam_ref, seed * 1000 + frame));
    INFO(t.message);
    REQUIRE(t.tracking);
    REQUIRE(t.ids.size() == object.size());
    const std::vector<Eigen::Vector2d> now = truth(frame);
    for (size_t k = 0; k < t.ids.size(); ++k) {
      INFO("corner " << t.ids[k]);
      CHECK((t.pixels[k] - now[static_cast<size_t>(t.ids[k])]).norm() <= kTrackTolPx);
    }

    CHECK(std::abs(t.motion_rms_px - RmsDistance(now, truth(frame - 1))) <= kMotionTolPx);
    CHECK(t.reprojection_rms_px <= kTrackTolPx);
    CHECK_THAT(t.T_cam_ref, IsometryNear(T_cam_ref, kRotTolRad, kTransTolM));
  }
}

TEST_CASE("CornerTracker follows an AprilTag board from its detected corners", "[corner_tracker]") {
  // Four 8 cm tags on a 30 cm board, as in config/scenarios/ur5e_apriltag.yaml.
  AprilTagBoard board;
  for (int i = 0; i < 4; ++i) {
    AprilTagBoardTag tag;
    tag.id = i;
    tag.size_m = 0.08;
    tag.T_board_tag.translation() = Eigen::Vector3d(i % 2 ? 0.075 : -0.075, i / 2 ? 0.075 : -0.075, 0.0);
    board.tags.push_back(tag);
  }
  board.margin_m = 0.015;
  board.Validate();
  Scene scene;
  scene.quads.push_back(board.Quad(std::make_shared<Texture>(MakeAprilTagBoardTexture(board, 32))));
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, RenderOptions());
  const Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  const AprilTagBoardObservation detected =
      DetectAprilTagBoard(renderer.Render(scene, MovingPose(centre, 0), 7), board, camera);
  REQUIRE(detected.found);
  REQUIRE(detected.object_points.size() == 16);

  CornerTracker tracker(camera, kGatePx, CornerTrackerOptions());
  tracker.Start(renderer.Render(scene, MovingPose(centre, 0), 7), detected.object_points,
                detected.image_points);
  for (int frame = 1; frame < 10; ++frame) {
    INFO("frame " << frame);
    const Eigen::Isometry3d T_cam_ref = MovingPose(centre, frame);
    const TrackedPose t = tracker.Track(renderer.Render(scene, T_cam_ref, 7 + frame));
    INFO(t.message);
    REQUIRE(t.tracking);
    CHECK(t.ids.size() == 16);
    for (size_t k = 0; k < t.ids.size(); ++k) {
      const Eigen::Vector2d expected =
          Project(camera, T_cam_ref * detected.object_points[static_cast<size_t>(t.ids[k])]);
      CHECK((t.pixels[k] - expected).norm() <= kTagTrackTolPx);
    }
    CHECK_THAT(t.T_cam_ref, IsometryNear(T_cam_ref, kRotTolRad, kTransTolM));
  }
}

TEST_CASE("CornerTracker loses a blank frame, says why, and starts again", "[corner_tracker]") {
  const ChessboardTarget target;
  const Scene scene = test::ChessboardScene(target);
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, RenderOptions());
  const GrayImage board = renderer.Render(scene, MovingPose(test::BoardCentre(target), 0), 3);
  const TargetObservation detected = DetectChessboard(board, target, camera);
  REQUIRE(detected.found);
  CornerTracker tracker(camera, kGatePx, CornerTrackerOptions());
  CHECK_THAT(tracker.Track(board).message, Catch::Contains("not tracking"));

  tracker.Start(board, target.InnerCorners(), detected.corners);
  GrayImage blank = board;
  blank.pixels.assign(blank.pixels.size(), 128);
  const TrackedPose lost = tracker.Track(blank);
  CHECK_FALSE(lost.tracking);
  CHECK_FALSE(lost.message.empty());
  CHECK_FALSE(tracker.tracking());
  CHECK_THAT(tracker.Track(board).message, Catch::Contains("not tracking"));

  tracker.Start(board, target.InnerCorners(), detected.corners);
  const TrackedPose again = tracker.Track(board);
  CHECK(again.tracking);
  CHECK(again.motion_rms_px < kMotionTolPx);

  GrayImage small;
  small.width = 320;
  small.height = 240;
  small.pixels.assign(320 * 240, 0);
  CHECK_THAT(tracker.Track(small).message, Catch::Contains("image 320x240 but the camera is 640x480"));
  CHECK_FALSE(tracker.tracking());
}

TEST_CASE("CornerTracker refuses bad input naming it", "[corner_tracker]") {
  const CameraModel camera = test::DistortedCamera();
  CornerTrackerOptions options;
  options.window_px = 1;
  CHECK_THROWS_WITH(CornerTracker(camera, kGatePx, options), Catch::Contains("window_px"));
  options = CornerTrackerOptions();
  options.pyramid_levels = -1;
  CHECK_THROWS_WITH(CornerTracker(camera, kGatePx, options), Catch::Contains("pyramid_levels"));
  options = CornerTrackerOptions();
  options.min_points_fraction = 0.0;
  CHECK_THROWS_WITH(CornerTracker(camera, kGatePx, options), Catch::Contains("min_points_fraction"));
  CHECK_THROWS_WITH(CornerTracker(camera, 0.0, CornerTrackerOptions()),
                    Catch::Contains("max_reprojection_rms_px"));

  CornerTracker tracker(camera, kGatePx, CornerTrackerOptions());
  GrayImage image;
  image.width = camera.width;
  image.height = camera.height;
  image.pixels.assign(static_cast<size_t>(image.width) * image.height, 0);
  const std::vector<Eigen::Vector3d> object(4, Eigen::Vector3d::Zero());
  CHECK_THROWS_WITH(tracker.Start(image, object, std::vector<Eigen::Vector2d>(3)),
                    Catch::Contains("4 target points and 3 pixels"));
  CHECK_THROWS_WITH(tracker.Start(image, std::vector<Eigen::Vector3d>(3), std::vector<Eigen::Vector2d>(3)),
                    Catch::Contains("at least 4"));
  GrayImage small = image;
  small.width = 320;
  CHECK_THROWS_AS(tracker.Start(small, object, std::vector<Eigen::Vector2d>(4)), std::invalid_argument);
  CHECK_FALSE(tracker.tracking());
}

}  // namespace
}  // namespace handeye::vision
