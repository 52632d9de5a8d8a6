#include "handeye/vision/target_detector.h"

#include <stdexcept>

#include <catch2/catch.hpp>

#include "handeye/vision/renderer.h"
#include "scene_fixtures.h"
#include "support/matchers.h"

namespace handeye::vision {
namespace {

using handeye::test::IsometryNear;
using test::Deg;

// The brief's pose accuracy at 0.5 m from 54 corners with 0.1-0.3 px errors.
constexpr double kRotTolRad = 0.1 * M_PI / 180.0;
constexpr double kTransTolM = 1e-3;
// Corners in the right order land within a fraction of a pixel of the truth; a wrong order
// puts some of them a square (tens of pixels) away.
constexpr double kCornerTolPx = 1.0;
// RMS reprojection after PnP: the corner noise, well under half a pixel.
constexpr double kRmsTolPx = 0.5;

TEST_CASE("DetectChessboard recovers the pose and the corner order", "[target_detector]") {
  const ChessboardTarget target;
  const Scene scene = test::ChessboardScene(target);
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, RenderOptions());
  const double in_plane_deg = GENERATE(0.0, 90.0, 180.0, 270.0, 160.0);
  const double tilt_deg = GENERATE(0.0, 35.0, 50.0);
  const Eigen::Isometry3d T_cam_ref = test::LookAt(
      test::BoardCentre(target), test::Tilt(Deg(0.4 * tilt_deg), Deg(tilt_deg), Deg(in_plane_deg)),
      0.5);
  INFO("in-plane " << in_plane_deg << " deg, tilt " << tilt_deg << " deg");
  const TargetObservation observation =
      DetectChessboard(renderer.Render(scene, T_cam_ref, 21), target, camera);
  REQUIRE(observation.found);
  CHECK(observation.message.empty());
  CHECK_THAT(observation.T_cam_target, IsometryNear(T_cam_ref, kRotTolRad, kTransTolM));
  CHECK(observation.reprojection_rms_px <= kRmsTolPx);
  const auto corners = target.InnerCorners();
  REQUIRE(observation.corners.size() == corners.size());
  for (size_t k = 0; k < corners.size(); ++k) {
    INFO("corner " << k);
    CHECK((observation.corners[k] - Project(camera, T_cam_ref * corners[k])).norm() <= kCornerTolPx);
  }
}

TEST_CASE("DetectChessboard reports a missing board as a status", "[target_detector]") {
  const CameraModel camera;
  Scene empty;
  const GrayImage image = Renderer(camera, RenderOptions()).Render(empty, Eigen::Isometry3d::Identity(), 1);
  const TargetObservation observation = DetectChessboard(image, ChessboardTarget(), camera);
  CHECK_FALSE(observation.found);
  CHECK_THAT(observation.message, Catch::Contains("no 9 x 6 chessboard"));
}

TEST_CASE("DetectChessboard refuses bad input", "[target_detector]") {
  const CameraModel camera;
  GrayImage image;
  image.width = 320;
  image.height = 240;
  image.pixels.assign(320 * 240, 0);
  CHECK_THROWS_WITH(DetectChessboard(image, ChessboardTarget(), camera),
                    Catch::Contains("camera 640 x 480"));
  ChessboardTarget symmetric;
  symmetric.inner_cols = 8;
  CHECK_THROWS_AS(DetectChessboard(image, symmetric, camera), std::invalid_argument);
}

}  // namespace
}  // namespace handeye::vision
