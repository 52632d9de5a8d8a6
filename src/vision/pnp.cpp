#include "pnp.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

namespace handeye::vision::detail {
void CameraMats(const CameraModel& camera, cv::Mat* K, cv::Mat* dist) {
  cv::eigen2cv(CameraMatrix(camera), *K);
  cv::eigen2cv(Eigen::Matrix<double, 5, 1>(camera.distortion), *dist);
}

Eigen::Isometry3d ToIsometry(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Matrix3d R_cam_ref;
  Eigen::Vector3d t_cam_ref;
  cv::cv2eigen(R, R_cam_ref);
  cv::cv2eigen(tvec, t_cam_ref);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R_cam_ref;
  T.translation() = t_cam_ref;
  return T;
}

void CheckDetectorInput(const char* who, const GrayImage& image, const CameraModel& camera) {
  camera.Validate();
  if (image.width != camera.width || image.height != camera.height ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height) {
    throw std::invalid_argument(std::string(who) + ": image " + std::to_string(image.width) +
                                " x " + std::to_string(image.height) + " with " +
                                std::to_string(image.pixels.size()) + " pixels, camera " +
                                std::to_string(camera.width) + " x " +
                                std::to_string(camera.height));
  }
}

bool ReprojectionRms(const CameraModel& camera, const Eigen::Isometry3d& T_cam_ref,
                     const std::vector<Eigen::Vector3d>& object,
                     const std::vector<Eigen::Vector2d>& pixels, double* rms_px,
                     std::string* message) {
  double sum2 = 0.0;
  for (size_t k = 0; k < object.size(); ++k) {
    const Eigen::Vector3d p_cam = T_cam_ref * object[k];
    if (p_cam.z() <= 0.0) {
      *message = "solvePnP put corner " + std::to_string(k) + " behind the camera";
      return false;
    }
    sum2 += (Project(camera, p_cam) - pixels[k]).squaredNorm();
  }
  *rms_px = std::sqrt(sum2 / static_cast<double>(object.size()));
  return true;
}

PnpResult SolvePlanarPnp(const std::vector<Eigen::Vector3d>& object,
                         const std::vector<Eigen::Vector2d>& pixels, const CameraModel& camera) {
  PnpResult result;
  if (object.size() < 4 || object.size() != pixels.size()) {
    result.message = "PnP needs 4 or more points, got " + std::to_string(object.size());
    return result;
  }
  std::vector<cv::Point3d> cv_object;
  std::vector<cv::Point2d> cv_pixels;
  for (size_t k = 0; k < object.size(); ++k) {
    cv_object.emplace_back(object[k].x(), object[k].y(), object[k].z());
    cv_pixels.emplace_back(pixels[k].x(), pixels[k].y());
  }
  cv::Mat K, dist;
  CameraMats(camera, &K, &dist);
  std::vector<cv::Mat> rvecs, tvecs;
  try {
    if (object.size() == 4) {
      cv::solvePnPGeneric(cv_object, cv_pixels, K, dist, rvecs, tvecs, false, cv::SOLVEPNP_IPPE);
    } else {
      cv::Mat rvec, tvec;
      if (cv::solvePnP(cv_object, cv_pixels, K, dist, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE)) {
        rvecs.push_back(rvec);
        tvecs.push_back(tvec);
      }
    }
  } catch (const cv::Exception& e) {
    result.message = std::string("solvePnP failed: ") + e.what();
    return result;
  }
  if (rvecs.empty()) {
    result.message = "solvePnP failed";
    return result;
  }
  // The candidates (IPPE's two, or the one iterative solution) by their RMS; the best is
  // refined. The ambiguity compares IPPE's solutions before refinement: refined, the worse one
  // may slide into the better one's minimum and hide that the data fit both.
  std::vector<std::pair<double, size_t>> candidates;
  for (size_t s = 0; s < rvecs.size(); ++s) {
    double rms = 0.0;
    std::string why;
    if (ReprojectionRms(camera, ToIsometry(rvecs[s], tvecs[s]), object, pixels, &rms, &why)) {
      candidates.emplace_back(rms, s);
    } else if (result.message.empty()) {
      result.message = why;
    }
  }
  if (candidates.empty()) return result;
  std::sort(candidates.begin(), candidates.end());
  if (object.size() == 4) {
    // A solution behind the camera is no rival; exact data (RMS 0) with a rival is ambiguous.
    const double best = candidates.front().first;
    const double other =
        candidates.size() < 2 ? std::numeric_limits<double>::infinity() : candidates[1].first;
    result.ambiguity_ratio = best > 0.0 ? other / best
                             : other > 0.0 ? std::numeric_limits<double>::infinity()
                                           : 1.0;
  }
  cv::Mat rvec = rvecs[candidates.front().second], tvec = tvecs[candidates.front().second];
  cv::solvePnPRefineLM(cv_object, cv_pixels, K, dist, rvec, tvec);
  result.T_cam_ref = ToIsometry(rvec, tvec);
  if (!ReprojectionRms(camera, result.T_cam_ref, object, pixels, &result.rms_px, &result.message)) {
    return result;
  }
  result.ok = true;
  result.message.clear();
  return result;
}

}  // namespace handeye::vision::detail
