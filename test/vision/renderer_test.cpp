#include "handeye/vision/renderer.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "scene_fixtures.h"

namespace handeye::vision {
namespace {

using test::Deg;

// The brief's accuracy of rendered chessboard corners after cornerSubPix, pixels (median).
constexpr double kChessboardMedianTolPx = 0.3;
// AprilTag corners after cv::aruco's sub-pixel refinement, pixels (each corner).
constexpr double kAprilTagTolPx = 0.5;
// KLT between two renders after a known small motion, pixels (median over tracks).
constexpr double kKltMedianTolPx = 0.3;
constexpr int kMinKltCorners = 150;
// Noise statistics over 300k pixels: the standard deviation of a sample std is
// sigma / sqrt(2 n) = 0.003; rounding to integers adds 1/12 grey^2 of variance.
constexpr double kNoiseStdTol = 0.05;
constexpr double kNoiseMeanTol = 0.05;

cv::Mat AsMat(const GrayImage& image) {
  return cv::Mat(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels.data()))
      .clone();
}

double Median(std::vector<double> v) {
  REQUIRE(!v.empty());
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Distance of each detected corner to the nearest true projection (OpenCV may start at either
// end of an unrotated board; the spacing is far larger than the errors).
std::vector<double> CornerErrors(const std::vector<cv::Point2f>& detected,
                                 const std::vector<Eigen::Vector2d>& truth) {
  std::vector<double> errors;
  for (const cv::Point2f& c : detected) {
    double best = INFINITY;
    for (const Eigen::Vector2d& t : truth) best = std::min(best, (t - Eigen::Vector2d(c.x, c.y)).norm());
    errors.push_back(best);
  }
  return errors;
}

struct ChessboardCase {
  const char* name;
  Eigen::Matrix3d R_cam_ref;
  double distance_m;
  Eigen::Vector2d offset_m;
};

TEST_CASE("Rendered chessboards are found by OpenCV with sub-pixel accurate corners",
          "[renderer]") {
  const ChessboardTarget target;
  const Scene scene = test::ChessboardScene(target);
  const bool distorted = GENERATE(false, true);
  const CameraModel camera = distorted ? test::DistortedCamera() : CameraModel();
  const Renderer renderer(camera, RenderOptions());  // default: S = 3, noise sigma 2
  const ChessboardCase cases[] = {
      {"frontal", Eigen::Matrix3d::Identity(), 0.5, {0.0, 0.0}},
      {"off-centre", test::Tilt(Deg(10), Deg(-15), Deg(5)), 0.55, {0.08, -0.05}},
      {"oblique 50 deg about y", test::Tilt(0, Deg(50), 0), 0.5, {0.0, 0.0}},
      {"oblique 50 deg about x", test::Tilt(Deg(-50), 0, Deg(10)), 0.45, {0.0, 0.02}},
      {"in-plane 30 deg, far", test::Tilt(Deg(20), Deg(20), Deg(30)), 0.9, {0.0, 0.0}},
  };
  for (const ChessboardCase& c : cases) {
    INFO("pose " << c.name << ", distortion " << distorted);
    const Eigen::Isometry3d T_cam_ref =
        test::LookAt(test::BoardCentre(target), c.R_cam_ref, c.distance_m, c.offset_m);
    const cv::Mat image = AsMat(renderer.Render(scene, T_cam_ref, 7));
    std::vector<cv::Point2f> corners;
    REQUIRE(cv::findChessboardCorners(image, cv::Size(target.inner_cols, target.inner_rows),
                                      corners,
                                      cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE));
    REQUIRE(corners.size() == target.InnerCorners().size());
    cv::cornerSubPix(image, corners, cv::Size(5, 5), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
    std::vector<Eigen::Vector2d> truth;
    for (const Eigen::Vector3d& p : target.InnerCorners()) truth.push_back(Project(camera, T_cam_ref * p));
    const double median = Median(CornerErrors(corners, truth));
    INFO("median corner error " << median << " px");
    CHECK(median <= kChessboardMedianTolPx);
  }
}

TEST_CASE("Rendered AprilTags are decoded by cv::aruco with accurate corners", "[renderer]") {
  const int id = GENERATE(0, 17, 586);
  const AprilTagTarget tag{id, 0.12};
  Scene scene;
  scene.quads.push_back(tag.Quad(std::make_shared<Texture>(MakeAprilTagTexture(id, 16))));
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, RenderOptions());
  const Eigen::Isometry3d T_cam_ref =
      test::LookAt(Eigen::Vector3d::Zero(), test::Tilt(Deg(25), Deg(-30), Deg(15)), 0.5);
  const cv::Mat image = AsMat(renderer.Render(scene, T_cam_ref, 3));

  const auto dictionary = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  auto parameters = cv::aruco::DetectorParameters::create();
  parameters->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  std::vector<int> ids;
  std::vector<std::vector<cv::Point2f>> corners;
  cv::aruco::detectMarkers(image, dictionary, corners, ids, parameters);
  REQUIRE(ids.size() == 1);
  CHECK(ids[0] == id);
  const auto truth = tag.Corners();
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d expected = Project(camera, T_cam_ref * truth[k]);
    const double error = (expected - Eigen::Vector2d(corners[0][k].x, corners[0][k].y)).norm();
    INFO("tag " << id << " corner " << k << " error " << error << " px");
    CHECK(error <= kAprilTagTolPx);
  }
}

// Boxes at different depths in front of a textured wall.
Scene BoxScene() {
  Scene scene;
  auto wall = std::make_shared<Texture>(MakeRandomTexture(512, 384, 11));
  TexturedQuad back{Eigen::Isometry3d::Identity(), 1.6, 1.2, wall};
  back.T_ref_quad.translation() = Eigen::Vector3d(-0.8, -0.6, 1.6);
  scene.quads.push_back(back);
  const Eigen::Vector3d centres[] = {{-0.15, -0.05, 0.7}, {0.2, 0.1, 0.95}, {0.0, 0.25, 1.2}};
  for (int k = 0; k < 3; ++k) {
    Eigen::Isometry3d T_ref_box = Eigen::Isometry3d::Identity();
    T_ref_box.linear() = test::Tilt(Deg(20 + 10 * k), Deg(35 - 15 * k), Deg(10 * k));
    T_ref_box.translation() = centres[k];
    scene.AddBox(T_ref_box, Eigen::Vector3d(0.18, 0.14, 0.16),
                 std::make_shared<Texture>(MakeRandomTexture(256, 256, 100 + k)));
  }
  return scene;
}

TEST_CASE("KLT tracks on a textured 3D scene follow the true motion", "[renderer]") {
  const Scene scene = BoxScene();
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, RenderOptions());
  const Eigen::Isometry3d T_cam1_ref = Eigen::Isometry3d::Identity();
  // A small motion with rotation and translation, so that parallax separates the depths.
  Eigen::Isometry3d T_cam2_cam1 = Eigen::Isometry3d::Identity();
  T_cam2_cam1.linear() = test::Tilt(Deg(0.6), Deg(-1.0), Deg(0.8));
  T_cam2_cam1.translation() = Eigen::Vector3d(0.012, -0.006, 0.01);
  const Eigen::Isometry3d T_cam2_ref = T_cam2_cam1 * T_cam1_ref;
  const cv::Mat image1 = AsMat(renderer.Render(scene, T_cam1_ref, 1));
  const cv::Mat image2 = AsMat(renderer.Render(scene, T_cam2_ref, 2));

  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(image1, corners, 500, 0.01, 8.0);
  INFO("goodFeaturesToTrack found " << corners.size());
  REQUIRE(static_cast<int>(corners.size()) >= kMinKltCorners);
  std::vector<cv::Point2f> tracked;
  std::vector<uint8_t> status;
  std::vector<float> error;
  cv::calcOpticalFlowPyrLK(image1, image2, corners, tracked, status, error, cv::Size(21, 21), 3,
                           cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-3));
  std::vector<double> errors;
  for (size_t k = 0; k < corners.size(); ++k) {
    if (!status[k]) continue;
    Eigen::Vector3d p_cam1;
    const Eigen::Vector3d ray = Unproject(camera, Eigen::Vector2d(corners[k].x, corners[k].y));
    if (!test::RayCast(scene, T_cam1_ref, ray, &p_cam1)) continue;
    const Eigen::Vector3d p_cam2 = T_cam2_cam1 * p_cam1;
    errors.push_back((Project(camera, p_cam2) - Eigen::Vector2d(tracked[k].x, tracked[k].y)).norm());
  }
  REQUIRE(static_cast<int>(errors.size()) >= kMinKltCorners);
  const double median = Median(errors);
  INFO("median KLT error " << median << " px over " << errors.size() << " tracks");
  CHECK(median <= kKltMedianTolPx);
}

std::shared_ptr<Texture> Uniform(uint8_t value) {
  GrayImage image;
  image.width = image.height = 4;
  image.pixels.assign(16, value);
  return std::make_shared<Texture>(MakeTexture(image));
}

TEST_CASE("The nearer quad occludes the farther one in either scene order", "[renderer]") {
  RenderOptions options;
  options.noise_sigma = 0.0;
  const Renderer renderer(CameraModel(), options);
  TexturedQuad near{Eigen::Isometry3d::Identity(), 0.2, 0.2, Uniform(20)};
  near.T_ref_quad.translation() = Eigen::Vector3d(-0.1, -0.1, 0.5);
  TexturedQuad far{Eigen::Isometry3d::Identity(), 0.6, 0.6, Uniform(220)};
  far.T_ref_quad.translation() = Eigen::Vector3d(-0.3, -0.3, 1.0);
  for (const bool near_first : {true, false}) {
    Scene scene;
    scene.background = 128;
    scene.quads = near_first ? std::vector<TexturedQuad>{near, far}
                             : std::vector<TexturedQuad>{far, near};
    const GrayImage image = renderer.Render(scene, Eigen::Isometry3d::Identity(), 0);
    auto at = [&](int x, int y) { return int(image.pixels[y * image.width + x]); };
    INFO("near first " << near_first);
    CHECK(at(320, 240) == 20);   // centre: the near quad (0.2 m at 0.5 m: +-120 px)
    CHECK(at(320 + 150, 240) == 220);  // beside it: the far quad (+-180 px)
    CHECK(at(5, 5) == 128);      // corner: background
  }
}

// Tiles covered by one quad skip the per-sub-sample test, and quads behind a covering quad
// are dropped per tile: a quad piercing the covering wall and one smaller than a tile in front
// of it must still win exactly the pixels where they are nearest.
TEST_CASE("Quads piercing a covering quad and quads smaller than a tile are resolved per ray",
          "[renderer]") {
  RenderOptions options;
  options.noise_sigma = 0.0;
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, options);
  constexpr int kWall = 200, kPiercing = 40, kSmall = 90;
  TexturedQuad wall{Eigen::Isometry3d::Identity(), 4.0, 4.0, Uniform(kWall)};
  wall.T_ref_quad.translation() = Eigen::Vector3d(-2.0, -2.0, 1.0);
  // 0.8 m square turned 45 degrees about y through (0, 0, 1): nearer than the wall on one side.
  TexturedQuad piercing{Eigen::Isometry3d::Identity(), 0.8, 0.8, Uniform(kPiercing)};
  piercing.T_ref_quad.linear() = test::Tilt(0.0, Deg(45.0), 0.0);
  piercing.T_ref_quad.translation() =
      Eigen::Vector3d(0.0, 0.0, 1.0) - piercing.T_ref_quad.linear() * Eigen::Vector3d(0.4, 0.4, 0.0);
  // 1 cm at 0.9 m: about 6 pixels, inside one or two 8-pixel tiles.
  TexturedQuad small{Eigen::Isometry3d::Identity(), 0.01, 0.01, Uniform(kSmall)};
  small.T_ref_quad.translation() = Eigen::Vector3d(-0.3, 0.2, 0.9);
  Scene scene;
  scene.background = 128;
  scene.quads = {wall, piercing, small};
  const GrayImage image = renderer.Render(scene, Eigen::Isometry3d::Identity(), 0);

  // The quad hit by a ray, told by the plane of the hit point (the planes meet only on the
  // piercing line, and pixels near any edge are skipped below).
  const auto value_of = [&](const Eigen::Vector2d& pixel) {
    Eigen::Vector3d hit;
    if (!test::RayCast(scene, Eigen::Isometry3d::Identity(), Unproject(camera, pixel), &hit)) {
      return int(scene.background);
    }
    if (std::abs(hit.z() - 0.9) < 1e-9) return kSmall;
    if (std::abs(hit.z() - 1.0) < 1e-9) return kWall;
    return kPiercing;
  };
  int checked = 0, piercing_wins = 0, small_wins = 0, wall_wins = 0;
  for (int y = 1; y + 1 < image.height; ++y) {
    for (int x = 1; x + 1 < image.width; ++x) {
      const int expected = value_of(Eigen::Vector2d(x, y));
      // Pixels whose whole +-1 pixel neighbourhood sees the same quad (the sub-samples lie
      // within +-1/3 pixel).
      bool inside = true;
      for (const Eigen::Vector2d& d : {Eigen::Vector2d(-1, -1), Eigen::Vector2d(1, -1),
                                      Eigen::Vector2d(-1, 1), Eigen::Vector2d(1, 1)}) {
        inside = inside && value_of(Eigen::Vector2d(x, y) + d) == expected;
      }
      if (!inside) continue;
      ++checked;
      piercing_wins += expected == kPiercing;
      small_wins += expected == kSmall;
      wall_wins += expected == kWall;
      const int value = int(image.pixels[y * image.width + x]);
      if (value != expected) {
        INFO("pixel " << x << ", " << y);
        CHECK(value == expected);
      }
    }
  }
  // Each quad wins many pixels, so none is lost by the per-tile shortcuts.
  CHECK(piercing_wins > 10000);
  CHECK(small_wins >= 9);
  CHECK(wall_wins > 10000);
  CHECK(checked > image.width * image.height / 2);
}

TEST_CASE("One-sided quads are seen from the front only; box faces are", "[renderer]") {
  RenderOptions options;
  options.noise_sigma = 0.0;
  const Renderer renderer(CameraModel(), options);
  TexturedQuad quad{Eigen::Isometry3d::Identity(), 0.4, 0.4, Uniform(30), false};
  quad.T_ref_quad.translation() = Eigen::Vector3d(-0.2, -0.2, 1.0);  // front (-z) to the camera
  Scene scene;
  scene.quads = {quad};
  const auto centre = [](const GrayImage& image) { return int(image.pixels[240 * 640 + 320]); };
  CHECK(centre(renderer.Render(scene, Eigen::Isometry3d::Identity(), 0)) == 30);
  // The same quad flipped about its x axis: its back faces the camera.
  scene.quads[0].T_ref_quad.linear() = test::Tilt(M_PI, 0, 0);
  scene.quads[0].T_ref_quad.translation() = Eigen::Vector3d(-0.2, 0.2, 1.0);
  CHECK(centre(renderer.Render(scene, Eigen::Isometry3d::Identity(), 0)) == 128);
  scene.quads[0].two_sided = true;
  CHECK(centre(renderer.Render(scene, Eigen::Isometry3d::Identity(), 0)) == 30);
  // A box around the camera shows nothing (all faces seen from inside); from outside, a face.
  Scene box;
  box.AddBox(Eigen::Isometry3d::Identity(), Eigen::Vector3d(1, 1, 1), Uniform(60));
  CHECK(centre(renderer.Render(box, Eigen::Isometry3d::Identity(), 0)) == 128);
  Eigen::Isometry3d T_cam_box = Eigen::Isometry3d::Identity();
  T_cam_box.translation() = Eigen::Vector3d(0, 0, 2.0);
  CHECK(centre(renderer.Render(box, T_cam_box, 0)) == 60);
}

TEST_CASE("A quad that reaches behind the camera is clipped, not lost", "[renderer]") {
  RenderOptions options;
  options.noise_sigma = 0.0;
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, options);
  // A floor 0.3 m below the camera (y down), from 1 m behind it to 5 m ahead: its +y normal
  // frame is the quad's x = cam x, y = cam z.
  TexturedQuad floor{Eigen::Isometry3d::Identity(), 4.0, 6.0, Uniform(40)};
  floor.T_ref_quad.linear() << 1, 0, 0,  //
      0, 0, -1,                          //
      0, 1, 0;
  floor.T_ref_quad.translation() = Eigen::Vector3d(-2.0, 0.3, -1.0);
  Scene scene;
  scene.quads = {floor};
  const GrayImage image = renderer.Render(scene, Eigen::Isometry3d::Identity(), 0);
  auto at = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector2d px = Project(camera, p);
    const long x = std::lround(px.x()), y = std::lround(px.y());
    REQUIRE((x >= 0 && x < image.width && y >= 0 && y < image.height));
    return int(image.pixels[y * image.width + x]);
  };
  CHECK(at({0.0, 0.3, 1.0}) == 40);    // on the floor near the camera, bottom rows
  CHECK(at({0.3, 0.3, 4.0}) == 40);    // on the floor far ahead
  CHECK(at({0.0, -0.3, 2.0}) == 128);  // above the horizon: background
}

TEST_CASE("Rendering is deterministic in the seed with the configured noise", "[renderer]") {
  Scene scene;
  scene.background = 100;
  RenderOptions options;
  options.noise_sigma = 2.0;
  const Renderer renderer(CameraModel(), options);
  const GrayImage a = renderer.Render(scene, Eigen::Isometry3d::Identity(), 5);
  const GrayImage b = renderer.Render(scene, Eigen::Isometry3d::Identity(), 5);
  const GrayImage c = renderer.Render(scene, Eigen::Isometry3d::Identity(), 6);
  CHECK(a.pixels == b.pixels);
  CHECK(a.pixels != c.pixels);
  double sum = 0.0, sum2 = 0.0;
  for (const uint8_t v : a.pixels) {
    sum += v;
    sum2 += double(v) * v;
  }
  const double n = static_cast<double>(a.pixels.size());
  const double mean = sum / n;
  const double std = std::sqrt(sum2 / n - mean * mean);
  CHECK(std::abs(mean - 100.0) <= kNoiseMeanTol);
  CHECK(std::abs(std - std::sqrt(4.0 + 1.0 / 12.0)) <= kNoiseStdTol);

  const Scene board = test::ChessboardScene(ChessboardTarget());
  const Eigen::Isometry3d T = test::LookAt(test::BoardCentre(ChessboardTarget()),
                                           test::Tilt(Deg(10), Deg(20), 0), 0.6);
  CHECK(renderer.Render(board, T, 9).pixels == renderer.Render(board, T, 9).pixels);
}

TEST_CASE("Exposure gain and blur act on the radiance", "[renderer]") {
  RenderOptions options;
  options.noise_sigma = 0.0;
  options.exposure_gain = 1.5;
  Scene scene;
  scene.background = 100;
  CHECK(Renderer(CameraModel(), options).Render(scene, Eigen::Isometry3d::Identity(), 0).pixels[0] ==
        150);
  // The per-frame exposure scale multiplies the configured gain.
  CHECK(Renderer(CameraModel(), options).Render(scene, Eigen::Isometry3d::Identity(), 0, 0.8).pixels[0] ==
        120);
  CHECK_THROWS_WITH(Renderer(CameraModel(), options).Render(scene, Eigen::Isometry3d::Identity(), 0, -1.0),
                    Catch::Contains("exposure_scale"));
  // A sharp vertical edge blurred by sigma 2 px: the pixel 2 px from the edge is at
  // Phi(-1) of the step (the edge lies between two pixel centres).
  TexturedQuad right{Eigen::Isometry3d::Identity(), 1.0, 1.0, Uniform(200)};
  right.T_ref_quad.translation() = Eigen::Vector3d(0.0, -0.5, 1.0);  // x >= 0: pixels >= 320
  scene.quads.push_back(right);
  options.exposure_gain = 1.0;
  options.blur_sigma_px = 2.0;
  const GrayImage image = Renderer(CameraModel(), options).Render(scene, Eigen::Isometry3d::Identity(), 0);
  const double phi = 0.5 * std::erfc((2.5 / 2.0) / std::sqrt(2.0));  // 2.5 px from the edge
  CHECK(std::abs(image.pixels[240 * 640 + 317] - (100.0 + 100.0 * phi)) <= 1.0);
  CHECK(std::abs(image.pixels[240 * 640 + 322] - (200.0 - 100.0 * phi)) <= 1.0);
}

TEST_CASE("Bad options and quads are refused with their name", "[renderer]") {
  RenderOptions options;
  options.supersampling = 0;
  CHECK_THROWS_WITH(options.Validate(), Catch::Contains("supersampling 0"));
  options = RenderOptions();
  options.noise_sigma = -1.0;
  CHECK_THROWS_WITH(options.Validate(), Catch::Contains("noise_sigma"));
  options = RenderOptions();
  options.exposure_gain = 0.0;
  CHECK_THROWS_WITH(Renderer(CameraModel(), options), Catch::Contains("exposure_gain"));
  options = RenderOptions();
  options.supersampling = 1;
  const Renderer renderer(CameraModel(), options);
  Scene scene;
  scene.quads.push_back(TexturedQuad{Eigen::Isometry3d::Identity(), 1.0, 1.0, nullptr});
  CHECK_THROWS_WITH(renderer.Render(scene, Eigen::Isometry3d::Identity(), 0),
                    Catch::Contains("quad 0 has no texture"));
  scene.quads[0].texture = Uniform(1);
  scene.quads[0].size_y_m = 0.0;
  CHECK_THROWS_WITH(renderer.Render(scene, Eigen::Isometry3d::Identity(), 0),
                    Catch::Contains("quad 0: size"));
}

TEST_CASE("Targets refuse symmetric boards and bad texture parameters", "[scene]") {
  ChessboardTarget square;
  square.inner_cols = square.inner_rows = 7;
  CHECK_THROWS_WITH(square.Validate(), Catch::Contains("symmetric"));
  ChessboardTarget even;
  even.inner_cols = 8;
  even.inner_rows = 6;
  CHECK_THROWS_WITH(even.Validate(), Catch::Contains("symmetric"));
  ChessboardTarget half_margin;
  half_margin.margin_squares = 0.3;
  CHECK_THROWS_WITH(MakeChessboardTexture(half_margin, 5), Catch::Contains("whole number"));
  CHECK_THROWS_WITH(MakeAprilTagTexture(587, 4), Catch::Contains("tag_id 587"));
  const Texture board = MakeChessboardTexture(ChessboardTarget(), 8);
  CHECK(board.image.width == (10 + 2) * 8);
  CHECK(board.image.height == (7 + 2) * 8);
  CHECK(board.image.pixels[0] == 255);                       // margin
  CHECK(board.image.pixels[8 * board.image.width + 8] == 0);  // square (0, 0) is black
  CHECK(board.mips.back().width == 1);
  CHECK(board.mips.back().height == 1);
}

}  // namespace
}  // namespace handeye::vision
