#include "handeye/vision/corner_tracker.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>
#include <visp3/klt/vpKltOpencv.h>

#include "pnp.h"

namespace handeye::vision {
namespace {

// The least a planar PnP needs.
constexpr int kMinPnpPoints = 4;

TrackedPose Lost(std::string message) {
  TrackedPose out;
  out.message = std::move(message);
  return out;
}

cv::Mat Wrap(const GrayImage& image) {
  return cv::Mat(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels.data()));
}

}  // namespace

void CornerTrackerOptions::Validate() const {
  if (window_px < 3 || window_px > 101) {
    throw std::invalid_argument("window_px must be within 3..101, got " + std::to_string(window_px));
  }
  if (pyramid_levels < 0 || pyramid_levels > 8) {
    throw std::invalid_argument("pyramid_levels must be within 0..8, got " +
                                std::to_string(pyramid_levels));
  }
  if (!(min_points_fraction > 0.0 && min_points_fraction <= 1.0)) {
    throw std::invalid_argument("min_points_fraction must be in (0, 1], got " +
                                std::to_string(min_points_fraction));
  }
}

struct CornerTracker::Impl {
  CameraModel camera;
  double max_reprojection_rms_px = 0.0;
  CornerTrackerOptions options;
  vpKltOpencv klt;
  bool tracking = false;
  std::vector<Eigen::Vector3d> object_ref;  // the starting points, by index
  int min_points = kMinPnpPoints;
  // The PnP's input, kept between frames.
  std::vector<Eigen::Vector3d> object_now;
};

CornerTracker::CornerTracker(const CameraModel& camera, double max_reprojection_rms_px,
                             const CornerTrackerOptions& options)
    : impl_(std::make_unique<Impl>()) {
  camera.Validate();
  options.Validate();
  if (!(max_reprojection_rms_px > 0.0) || !std::isfinite(max_reprojection_rms_px)) {
    throw std::invalid_argument("max_reprojection_rms_px must be a positive number");
  }
  impl_->camera = camera;
  impl_->max_reprojection_rms_px = max_reprojection_rms_px;
  impl_->options = options;
  impl_->klt.setWindowSize(options.window_px);
  impl_->klt.setPyramidLevels(options.pyramid_levels);
}

CornerTracker::~CornerTracker() = default;

bool CornerTracker::tracking() const { return impl_->tracking; }

void CornerTracker::Start(const GrayImage& image, const std::vector<Eigen::Vector3d>& object_ref,
                          const std::vector<Eigen::Vector2d>& pixels) {
  detail::CheckDetectorInput("CornerTracker::Start", image, impl_->camera);
  if (object_ref.size() != pixels.size() || object_ref.size() < size_t{kMinPnpPoints}) {
    throw std::invalid_argument("CornerTracker::Start: " + std::to_string(object_ref.size()) +
                                " target points and " + std::to_string(pixels.size()) +
                                " pixels; needs as many of each, at least 4");
  }
  Impl& m = *impl_;
  m.object_ref = object_ref;
  const int n = static_cast<int>(object_ref.size());
  m.min_points = std::max(kMinPnpPoints, static_cast<int>(std::ceil(m.options.min_points_fraction * n)));
  std::vector<cv::Point2f> points;
  std::vector<long> ids;
  for (int k = 0; k < n; ++k) {
    points.emplace_back(static_cast<float>(pixels[k].x()), static_cast<float>(pixels[k].y()));
    ids.push_back(k);
  }
  m.klt.initTracking(Wrap(image), points, ids);
  m.tracking = true;
}

TrackedPose CornerTracker::Track(const GrayImage& image) {
  Impl& m = *impl_;
  if (!m.tracking) return Lost("not tracking: no detection to start from since the last loss");
  if (image.width != m.camera.width || image.height != m.camera.height ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height) {
    m.tracking = false;
    return Lost("image " + std::to_string(image.width) + "x" + std::to_string(image.height) +
                " but the camera is " + std::to_string(m.camera.width) + "x" +
                std::to_string(m.camera.height));
  }
  try {
    m.klt.track(Wrap(image));
  } catch (const std::exception& e) {
    m.tracking = false;
    return Lost(std::string("KLT failed: ") + e.what());
  }
  const std::vector<cv::Point2f> now = m.klt.getFeatures();
  const std::vector<cv::Point2f> before = m.klt.getPrevFeatures();
  const std::vector<long> ids = m.klt.getFeaturesId();
  const int n = static_cast<int>(now.size());
  if (n < m.min_points) {
    m.tracking = false;
    return Lost(std::to_string(n) + " of " + std::to_string(m.object_ref.size()) +
                " points tracked, fewer than " + std::to_string(m.min_points));
  }
  TrackedPose out;
  double sum2 = 0.0;
  m.object_now.clear();
  for (int k = 0; k < n; ++k) {
    const cv::Point2f d = now[k] - before[k];
    sum2 += static_cast<double>(d.x) * d.x + static_cast<double>(d.y) * d.y;
    out.ids.push_back(static_cast<int>(ids[k]));
    out.pixels.emplace_back(now[k].x, now[k].y);
    m.object_now.push_back(m.object_ref[static_cast<size_t>(ids[k])]);
  }
  out.motion_rms_px = std::sqrt(sum2 / n);
  const detail::PnpResult pnp = detail::SolvePlanarPnp(m.object_now, out.pixels, m.camera);
  if (!pnp.ok) {
    m.tracking = false;
    return Lost("PnP on the tracked points: " + pnp.message);
  }
  if (!(pnp.rms_px <= m.max_reprojection_rms_px)) {
    m.tracking = false;
    return Lost("reprojection error " + std::to_string(pnp.rms_px) + " px of the tracked points "
                "above the gate of " + std::to_string(m.max_reprojection_rms_px) + " px");
  }
  out.tracking = true;
  out.T_cam_ref = pnp.T_cam_ref;
  out.reprojection_rms_px = pnp.rms_px;
  return out;
}

}  // namespace handeye::vision
