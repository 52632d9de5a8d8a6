#include "handeye/vision/camera_model.h"

#include <stdexcept>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::vision {
namespace {

using test::IsMatrixNear;

// The model is the same polynomial as OpenCV's, evaluated in double in both: agreement to
// rounding, far below the brief's 1e-9 px.
constexpr double kProjectTolPx = 1e-9;
// Unproject iterates to 1e-12 in normalised units (6e-10 px at 600 px focal length).
constexpr double kRoundTripTolPx = 1e-9;
// cv::undistortPoints with 100 iterations converges to about this, in normalised units.
constexpr double kUndistortPointsTol = 1e-9;

CameraModel DistortedCamera() {
  CameraModel camera;
  camera.fx = 610.0;
  camera.fy = 605.0;
  camera.cx = 322.3;
  camera.cy = 236.8;
  camera.distortion << -0.28, 0.09, 0.0012, -0.0008, -0.012;
  return camera;
}

std::vector<Eigen::Vector3d> RandomPointsInView(const CameraModel& camera, uint64_t seed, int n) {
  uint64_t state = seed;
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < n; ++k) {
    const double x = (core::Uniform01(&state) * camera.width - camera.cx) / camera.fx;
    const double y = (core::Uniform01(&state) * camera.height - camera.cy) / camera.fy;
    const double z = 0.2 + 3.0 * core::Uniform01(&state);
    points.emplace_back(x * z, y * z, z);
  }
  return points;
}

TEST_CASE("Project matches cv::projectPoints with distortion", "[camera_model]") {
  const CameraModel camera = DistortedCamera();
  REQUIRE_NOTHROW(camera.Validate());
  const auto points = RandomPointsInView(camera, GENERATE(range(1, 6)), 200);
  std::vector<cv::Point3d> cv_points;
  for (const auto& p : points) cv_points.emplace_back(p.x(), p.y(), p.z());
  cv::Mat K, dist;
  cv::eigen2cv(CameraMatrix(camera), K);
  cv::eigen2cv(Eigen::Matrix<double, 5, 1>(camera.distortion), dist);
  std::vector<cv::Point2d> projected;
  cv::projectPoints(cv_points, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, dist, projected);
  for (size_t k = 0; k < points.size(); ++k) {
    CHECK_THAT(Project(camera, points[k]),
               IsMatrixNear(Eigen::Vector2d(projected[k].x, projected[k].y), kProjectTolPx));
  }
}

TEST_CASE("Unproject inverts Project and agrees with cv::undistortPoints", "[camera_model]") {
  const CameraModel camera = DistortedCamera();
  uint64_t state = 42;
  std::vector<cv::Point2d> pixels;
  for (int k = 0; k < 300; ++k) {
    pixels.emplace_back(core::Uniform01(&state) * (camera.width - 1),
                        core::Uniform01(&state) * (camera.height - 1));
  }
  cv::Mat K, dist;
  cv::eigen2cv(CameraMatrix(camera), K);
  cv::eigen2cv(Eigen::Matrix<double, 5, 1>(camera.distortion), dist);
  std::vector<cv::Point2d> undistorted;
  cv::undistortPoints(pixels, undistorted, K, dist, cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-15));
  for (size_t k = 0; k < pixels.size(); ++k) {
    const Eigen::Vector2d pixel(pixels[k].x, pixels[k].y);
    const Eigen::Vector3d ray = Unproject(camera, pixel);
    CHECK(ray.z() == 1.0);
    CHECK_THAT(Project(camera, ray), IsMatrixNear(pixel, kRoundTripTolPx));
    CHECK_THAT(Eigen::Vector2d(ray.head<2>()),
               IsMatrixNear(Eigen::Vector2d(undistorted[k].x, undistorted[k].y),
                            kUndistortPointsTol));
  }
}

TEST_CASE("Without distortion the model is the pinhole", "[camera_model]") {
  const CameraModel camera;
  const Eigen::Vector3d p(0.1, -0.2, 2.0);
  CHECK_THAT(Project(camera, p),
             IsMatrixNear(Eigen::Vector2d(600.0 * 0.05 + 319.5, 600.0 * -0.1 + 239.5), 1e-12));
  CHECK_THAT(Unproject(camera, Eigen::Vector2d(319.5 + 60.0, 239.5)),
             IsMatrixNear(Eigen::Vector3d(0.1, 0.0, 1.0), 1e-15));
}

TEST_CASE("CameraModel::Validate names the bad field", "[camera_model]") {
  CameraModel camera;
  camera.width = 0;
  CHECK_THROWS_WITH(camera.Validate(), Catch::Contains("width 0"));
  camera = CameraModel();
  camera.fy = -1.0;
  CHECK_THROWS_WITH(camera.Validate(), Catch::Contains("fy -1"));
  camera = CameraModel();
  camera.distortion[0] = -2.0;  // r (1 - 2 r^2) folds over at r = 0.41, inside the image
  CHECK_THROWS_WITH(camera.Validate(), Catch::Contains("folds over"));
  camera = CameraModel();
  camera.cx = std::nan("");
  CHECK_THROWS_WITH(camera.Validate(), Catch::Contains("cx"));
}

TEST_CASE("PoseCovarianceShape times the pixel variance is the covariance of PnP poses",
          "[camera_model][pnp]") {
  // A 9x6 chessboard of 3 cm squares, tilted, 0.5 m away: Monte Carlo over pixel noise of
  // 0.5 px, each pose from cv::solvePnP with the camera's distortion; the error as the
  // right perturbation (R Exp(n), t + n_t) of the truth.
  const CameraModel camera = DistortedCamera();
  std::vector<Eigen::Vector3d> object;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 9; ++c) object.emplace_back(0.03 * c - 0.12, 0.03 * r - 0.075, 0.0);
  }
  const Eigen::Isometry3d truth =
      core::MakeIsometry(Eigen::Vector3d(0.4, -0.3, 0.2), Eigen::Vector3d(0.02, -0.01, 0.5));
  const Eigen::Matrix<double, 6, 6> shape = PoseCovarianceShape(camera, truth, object);
  REQUIRE_FALSE(shape.isZero(0.0));
  constexpr double kSigmaPx = 0.5;
  const Eigen::Matrix<double, 6, 6> covariance = kSigmaPx * kSigmaPx * shape;
  cv::Mat K, dist;
  cv::eigen2cv(CameraMatrix(camera), K);
  cv::eigen2cv(Eigen::Matrix<double, 5, 1>(camera.distortion), dist);
  std::vector<cv::Point3d> cv_object;
  for (const Eigen::Vector3d& p : object) cv_object.emplace_back(p.x(), p.y(), p.z());
  uint64_t state = 5;
  constexpr int kTrials = 400;
  double nees_sum = 0.0;
  Eigen::Matrix<double, 6, 6> empirical = Eigen::Matrix<double, 6, 6>::Zero();
  for (int trial = 0; trial < kTrials; ++trial) {
    std::vector<cv::Point2d> pixels;
    for (const Eigen::Vector3d& p : object) {
      const Eigen::Vector2d u = Project(camera, truth * p);
      pixels.emplace_back(u.x() + kSigmaPx * core::StandardNormal(&state),
                          u.y() + kSigmaPx * core::StandardNormal(&state));
    }
    cv::Mat rvec, tvec;
    REQUIRE(cv::solvePnP(cv_object, pixels, K, dist, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE));
    Eigen::Vector3d r, t;
    cv::cv2eigen(rvec, r);
    cv::cv2eigen(tvec, t);
    Eigen::Matrix<double, 6, 1> e;
    e.head<3>() = core::LogSO3(truth.linear().transpose() * core::ExpSO3(r));
    e.tail<3>() = t - truth.translation();
    nees_sum += e.dot(covariance.ldlt().solve(e));
    empirical += e * e.transpose() / kTrials;
  }
  const double mean_nees = nees_sum / kTrials;
  INFO("mean NEES " << mean_nees << "\nempirical\n" << empirical << "\npredicted\n" << covariance);
  // Chi-square(6) has mean 6 and variance 12: the mean over 400 trials is 6 +- 0.17.
  CHECK(mean_nees > 5.4);
  CHECK(mean_nees < 6.6);
  for (int k = 0; k < 6; ++k) CHECK(std::abs(empirical(k, k) / covariance(k, k) - 1.0) < 0.25);
  // Too few points, or one behind the camera: nothing is claimed.
  CHECK(PoseCovarianceShape(camera, truth, {object[0], object[1]}).isZero(0.0));
  Eigen::Isometry3d behind = truth;
  behind.translation().z() = -0.5;
  CHECK(PoseCovarianceShape(camera, behind, object).isZero(0.0));
}

}  // namespace
}  // namespace handeye::vision
