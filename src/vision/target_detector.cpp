#include "handeye/vision/target_detector.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "pnp.h"

namespace handeye::vision {
namespace {

// cornerSubPix half window: 40 % of the smallest corner spacing, within these bounds (pixels),
// so that the window never reaches the next corner.
constexpr int kMinSubPixHalfWindow = 2;
constexpr int kMaxSubPixHalfWindow = 11;
constexpr int kSubPixIterations = 50;
constexpr double kSubPixEpsilonPx = 1e-3;
// The colour cue samples this fraction of a square around the square's centre.
constexpr double kCueSampleFraction = 0.25;

// Bilinear grey level at (x, y), clamped to the image.
double Sample(const cv::Mat& image, double x, double y) {
  x = std::clamp(x, 0.0, image.cols - 1.0);
  y = std::clamp(y, 0.0, image.rows - 1.0);
  const int x0 = std::min(static_cast<int>(x), image.cols - 2 < 0 ? 0 : image.cols - 2);
  const int y0 = std::min(static_cast<int>(y), image.rows - 2 < 0 ? 0 : image.rows - 2);
  const int x1 = std::min(x0 + 1, image.cols - 1), y1 = std::min(y0 + 1, image.rows - 1);
  const double fx = x - x0, fy = y - y0;
  const auto at = [&image](int xx, int yy) { return double(image.at<uint8_t>(yy, xx)); };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) +
         fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1));
}

// Mean grey level over a small grid around the centre of the square at grid offset (a, b)
// from corner `c` along the grid directions ex, ey (pixels per square).
double SquareMean(const cv::Mat& image, const cv::Point2f& c, const cv::Point2f& ex,
                  const cv::Point2f& ey, double a, double b) {
  double sum = 0.0;
  int n = 0;
  for (int i = -2; i <= 2; ++i) {
    for (int j = -2; j <= 2; ++j) {
      const double da = a + 0.5 * kCueSampleFraction * i, db = b + 0.5 * kCueSampleFraction * j;
      sum += Sample(image, c.x + da * ex.x + db * ey.x, c.y + da * ex.y + db * ey.y);
      ++n;
    }
  }
  return sum / n;
}

std::vector<cv::Point2f> Reordered(const std::vector<cv::Point2f>& corners, int cols, int rows,
                                   bool flip_x, bool flip_y) {
  std::vector<cv::Point2f> out(corners.size());
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < cols; ++i) {
      const int si = flip_x ? cols - 1 - i : i;
      const int sj = flip_y ? rows - 1 - j : j;
      out[static_cast<size_t>(j) * cols + i] = corners[static_cast<size_t>(sj) * cols + si];
    }
  }
  return out;
}

}  // namespace

TargetObservation DetectChessboard(const GrayImage& image, const ChessboardTarget& target,
                                   const CameraModel& camera) {
  target.Validate();
  detail::CheckDetectorInput("DetectChessboard", image, camera);
  TargetObservation observation;
  const cv::Mat grey(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels.data()));
  const int cols = target.inner_cols, rows = target.inner_rows;
  std::vector<cv::Point2f> corners;
  // FAST_CHECK: a frame without a board is rejected in milliseconds instead of seconds.
  if (!cv::findChessboardCorners(grey, cv::Size(cols, rows), corners,
                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE |
                                     cv::CALIB_CB_FAST_CHECK)) {
    observation.message = "no " + std::to_string(cols) + " x " + std::to_string(rows) +
                          " chessboard found";
    return observation;
  }

  // Half window from the smallest spacing between neighbouring corners.
  double spacing = 1e9;
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < cols; ++i) {
      const cv::Point2f& c = corners[static_cast<size_t>(j) * cols + i];
      if (i + 1 < cols) spacing = std::min(spacing, cv::norm(corners[j * cols + i + 1] - c));
      if (j + 1 < rows) spacing = std::min(spacing, cv::norm(corners[(j + 1) * cols + i] - c));
    }
  }
  const int half = std::clamp(static_cast<int>(0.4 * spacing), kMinSubPixHalfWindow,
                              kMaxSubPixHalfWindow);
  cv::cornerSubPix(grey, corners, cv::Size(half, half), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT,
                                    kSubPixIterations, kSubPixEpsilonPx));

  // Handedness: the board's x, y seen from its front are the image's x, y up to a rotation, so
  // the cross product of the grid directions is positive in the image (y down).
  auto handed = [&](const std::vector<cv::Point2f>& c) {
    const cv::Point2f ex = c[cols - 1] - c[0];
    const cv::Point2f ey = c[static_cast<size_t>(rows - 1) * cols] - c[0];
    return ex.x * ey.y - ex.y * ey.x > 0.0f;
  };
  std::vector<cv::Point2f> a = corners, b;
  if (handed(a)) {
    b = Reordered(corners, cols, rows, true, true);
  } else {
    a = Reordered(corners, cols, rows, true, false);
    b = Reordered(corners, cols, rows, false, true);
  }
  // Colour cue: the square beyond corner 0 (offset (-1/2, -1/2) squares) is black, its
  // neighbour along the row (offset (+1/2, -1/2)) white. Under a 180 degree rotation the
  // square beyond the new corner 0 is white, as the square counts are odd x even.
  auto cue = [&](const std::vector<cv::Point2f>& c) {
    const cv::Point2f ex = c[1] - c[0];
    const cv::Point2f ey = c[cols] - c[0];
    return SquareMean(grey, c[0], ex, ey, 0.5, -0.5) - SquareMean(grey, c[0], ex, ey, -0.5, -0.5);
  };
  corners = cue(a) >= cue(b) ? a : b;

  std::vector<cv::Point3f> object;
  for (const Eigen::Vector3d& p : target.InnerCorners()) {
    object.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()),
                        static_cast<float>(p.z()));
  }
  cv::Mat K, dist;
  detail::CameraMats(camera, &K, &dist);
  cv::Mat rvec, tvec;
  if (!cv::solvePnP(object, corners, K, dist, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE)) {
    observation.message = "solvePnP failed";
    return observation;
  }
  observation.T_cam_target = detail::ToIsometry(rvec, tvec);

  for (const cv::Point2f& c : corners) observation.corners.emplace_back(c.x, c.y);
  if (!detail::ReprojectionRms(camera, observation.T_cam_target, target.InnerCorners(),
                               observation.corners, &observation.reprojection_rms_px,
                               &observation.message)) {
    return observation;
  }
  observation.found = true;
  return observation;
}

}  // namespace handeye::vision
