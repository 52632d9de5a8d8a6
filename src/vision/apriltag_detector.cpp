#include "handeye/vision/apriltag_detector.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>
#include <string>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <visp3/core/vpImage.h>
#include <visp3/detection/vpDetectorAprilTag.h>

#include "pnp.h"

namespace handeye::vision {
namespace {

// ViSP's polygon lists a tag's corners as apriltag does (det->p: counter-clockwise in the
// tag's own y-up drawing, starting bottom-left); AprilTagTarget::Corners() index of each.
constexpr int kVispToCorner[4] = {1, 0, 3, 2};

// apriltag puts pixel (x, y)'s centre at (x + 0.5, y + 0.5); CameraModel (OpenCV) at (x, y).
constexpr double kAprilTagPixelShift = 0.5;

// "36h11 id: 17" -> 17; -1 when the message is not of that form.
int TagId(const std::string& message) {
  const std::string prefix = "36h11 id: ";
  if (message.compare(0, prefix.size(), prefix) != 0) return -1;
  try {
    size_t used = 0;
    const int id = std::stoi(message.substr(prefix.size()), &used);
    return used == message.size() - prefix.size() ? id : -1;
  } catch (const std::exception&) {
    return -1;
  }
}

}  // namespace

AprilTagBoardObservation DetectAprilTagBoard(const GrayImage& image, const AprilTagBoard& board,
                                             const CameraModel& camera) {
  board.Validate();
  detail::CheckDetectorInput("DetectAprilTagBoard", image, camera);
  AprilTagBoardObservation observation;

  vpImage<unsigned char> I(const_cast<unsigned char*>(image.pixels.data()),
                           static_cast<unsigned int>(image.height),
                           static_cast<unsigned int>(image.width), true);
  vpDetectorAprilTag detector(vpDetectorAprilTag::TAG_36h11);
  detector.setAprilTagNbThreads(1);
  detector.setAprilTagQuadDecimate(1.0f);
  detector.setAprilTagRefineEdges(true);
  detector.detect(I);

  // Detected corners by id; an id seen twice is a mistake of the scene or the decoder.
  std::map<int, std::array<Eigen::Vector2d, 4>> seen;
  std::map<int, int> count;
  for (size_t i = 0; i < detector.getNbObjects(); ++i) {
    const int id = TagId(detector.getMessage(i));
    const std::vector<vpImagePoint>& polygon = detector.getPolygon(i);
    if (id < 0 || polygon.size() != 4) continue;
    std::array<Eigen::Vector2d, 4> corners;
    for (int k = 0; k < 4; ++k) {
      corners[kVispToCorner[k]] =
          Eigen::Vector2d(polygon[k].get_u() - kAprilTagPixelShift, polygon[k].get_v() - kAprilTagPixelShift);
    }
    seen[id] = corners;
    ++count[id];
  }
  // The corners refined on the image: cornerSubPix within 0.6 of a bit of each corner, so
  // that its window sees the black border and the white quiet zone but no data bit.
  const cv::Mat grey(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels.data()));
  for (auto& [id, corners] : seen) {
    const double side = 0.25 * ((corners[1] - corners[0]).norm() + (corners[2] - corners[1]).norm() +
                                (corners[3] - corners[2]).norm() + (corners[0] - corners[3]).norm());
    const int half = std::clamp(static_cast<int>(0.6 * side / kAprilTagBlackBits), 2, 11);
    std::vector<cv::Point2f> points;
    for (const Eigen::Vector2d& c : corners) points.emplace_back(c.x(), c.y());
    cv::cornerSubPix(grey, points, cv::Size(half, half), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
    for (int k = 0; k < 4; ++k) corners[k] = Eigen::Vector2d(points[k].x, points[k].y);
  }
  std::vector<Eigen::Vector3d>& object = observation.object_points;
  std::vector<Eigen::Vector2d>& pixels = observation.image_points;
  for (const AprilTagBoardTag& tag : board.tags) {
    const auto it = seen.find(tag.id);
    if (it == seen.end() || count[tag.id] != 1) continue;
    observation.tag_ids.push_back(tag.id);
    observation.corners.push_back(it->second);
    const std::array<Eigen::Vector3d, 4> c = tag.BoardCorners();
    for (int k = 0; k < 4; ++k) {
      object.push_back(c[k]);
      pixels.push_back(it->second[k]);
    }
  }
  observation.tags_used = static_cast<int>(observation.tag_ids.size());
  if (observation.tags_used == 0) {
    observation.message = "none of the board's " + std::to_string(board.tags.size()) +
                          " tags found (" + std::to_string(detector.getNbObjects()) +
                          " tag36h11 tags in the image)";
    return observation;
  }

  const detail::PnpResult pnp = detail::SolvePlanarPnp(object, pixels, camera);
  if (!pnp.ok) {
    observation.message = pnp.message;
    return observation;
  }
  observation.T_cam_board = pnp.T_cam_ref;
  observation.reprojection_rms_px = pnp.rms_px;
  if (observation.tags_used == 1) {
    observation.ambiguity_ratio = pnp.ambiguity_ratio;
    observation.ambiguous = pnp.ambiguity_ratio < kAprilTagAmbiguityRatio;
  }
  observation.found = true;
  return observation;
}

}  // namespace handeye::vision
