#pragma once

// `handeye calibrate --images`: target poses from a folder of images, the way ViSP's and
// easy_handeye's offline tools take them. The parsing of the target spec is here, inline, so
// that `handeye` checks its options before it loads the vision module that reads the images.

#include <cstdint>
#include <exception>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/io/scenario_file.h"
#include "handeye/vision/camera_model.h"
#include "handeye/vision/scene.h"

namespace handeye::app {

/// The calibration target of --target: "chessboard:COLSxROWS:SQUARE_M" (inner corners, square
/// side in metres, e.g. chessboard:9x6:0.03), "apriltag:36h11:SIZE_M[:ID]" (one tag, the
/// side of its black square in metres, id 0 unless given; the target frame is the tag's) or
/// "apriltag-board:FILE" (a board of several tags, io::ReadAprilTagBoardFile; the target
/// frame is the board's).
struct TargetSpec {
  std::optional<vision::ChessboardTarget> chessboard;
  std::optional<vision::AprilTagBoard> apriltag;
};

// "apriltag:36h11:SIZE_M[:ID]" after its kind.
inline TargetSpec ParseAprilTagSpec(const std::string& spec, const std::string& bad) {
  std::vector<std::string> parts;
  for (size_t begin = 0;;) {
    const size_t end = spec.find(':', begin);
    parts.push_back(spec.substr(begin, end == std::string::npos ? std::string::npos : end - begin));
    if (end == std::string::npos) break;
    begin = end + 1;
  }
  if (parts.size() < 3 || parts.size() > 4 || parts[1] != "36h11") {
    throw std::invalid_argument(bad + "expected apriltag:36h11:SIZE_M[:ID] (family 36h11 only)");
  }
  vision::AprilTagBoardTag tag;
  try {
    size_t used = 0;
    tag.size_m = std::stod(parts[2], &used);
    if (used != parts[2].size()) throw std::invalid_argument(parts[2]);
    if (parts.size() == 4) {
      tag.id = std::stoi(parts[3], &used);
      if (used != parts[3].size()) throw std::invalid_argument(parts[3]);
    }
  } catch (const std::exception&) {
    throw std::invalid_argument(bad + "SIZE_M must be a number of metres and ID an integer");
  }
  vision::AprilTagBoard board;
  board.tags.push_back(tag);
  try {
    board.Validate();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(bad + e.what());
  }
  TargetSpec t;
  t.apriltag = board;
  return t;
}

/// Parses --target; throws std::invalid_argument naming the spec and what is wrong, or
/// io::InputError for a board file.
inline TargetSpec ParseTargetSpec(const std::string& spec) {
  const std::string bad = "--target '" + spec + "': ";
  const std::string kind = spec.substr(0, spec.find(':'));
  if (kind == "apriltag") return ParseAprilTagSpec(spec, bad);
  if (kind == "apriltag-board") {
    const size_t colon = spec.find(':');
    if (colon == std::string::npos || colon + 1 == spec.size()) {
      throw std::invalid_argument(bad + "expected apriltag-board:FILE");
    }
    TargetSpec t;
    t.apriltag = io::ReadAprilTagBoardFile(spec.substr(colon + 1));
    return t;
  }
  if (kind != "chessboard") {
    throw std::invalid_argument(bad + "unknown target '" + kind +
                                "' (chessboard:COLSxROWS:SQUARE_M, e.g. chessboard:9x6:0.03, "
                                "apriltag:36h11:SIZE_M[:ID] or apriltag-board:FILE)");
  }
  const size_t a = spec.find(':');
  const size_t b = spec.find(':', a + 1);
  const size_t x = spec.find('x', a + 1);
  if (a == std::string::npos || b == std::string::npos || x == std::string::npos || x > b) {
    throw std::invalid_argument(bad + "expected chessboard:COLSxROWS:SQUARE_M");
  }
  vision::ChessboardTarget board;
  try {
    size_t used = 0;
    const std::string cols = spec.substr(a + 1, x - a - 1);
    const std::string rows = spec.substr(x + 1, b - x - 1);
    const std::string side = spec.substr(b + 1);
    board.inner_cols = std::stoi(cols, &used);
    if (used != cols.size()) throw std::invalid_argument(cols);
    board.inner_rows = std::stoi(rows, &used);
    if (used != rows.size()) throw std::invalid_argument(rows);
    board.square_m = std::stod(side, &used);
    if (used != side.size()) throw std::invalid_argument(side);
  } catch (const std::exception&) {
    throw std::invalid_argument(bad + "COLS and ROWS (inner corners) must be integers and "
                                      "SQUARE_M a number of metres");
  }
  try {
    board.Validate();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(bad + e.what());
  }
  TargetSpec t;
  t.chessboard = board;
  return t;
}

/// The camera of --intrinsics: a ViSP camera XML (<root><camera> with image_width,
/// image_height and a model perspectiveProjWithDistortion, px py u0 v0 kud, or
/// perspectiveProjWithoutDistortion) or an OpenCV calibration YAML/XML (image_width,
/// image_height, camera_matrix, distortion_coefficients of 4, 5 or more values, the first five
/// used), told apart by the content. ViSP's kud maps to OpenCV's k1 (both distort the
/// normalised radius), kdu is ignored. Throws io::InputError naming the file and what is
/// missing or wrong.
vision::CameraModel ReadIntrinsics(const std::string& path);

/// One image of the folder and what was found in it.
struct ImageDetection {
  std::string path;
  bool found = false;
  std::string reason;  ///< why not, when not found
  Eigen::Isometry3d T_cam_target = Eigen::Isometry3d::Identity();
  double reprojection_rms_px = 0.0;
};

/// Reads every image (any format OpenCV reads, converted to grey) and observes the target with
/// the daemon's front end for it (pipeline::ChessboardFrontEnd or AprilTagFrontEnd, the
/// default reprojection gate) and the camera of `intrinsics_path`, in the order given. An
/// image that cannot be read, has another size than the camera's or shows no usable target is
/// reported with the reason, not thrown. Throws io::InputError for the intrinsics, std::invalid_argument for the spec.
std::vector<ImageDetection> DetectInImages(const std::vector<std::string>& paths,
                                           const std::string& intrinsics_path,
                                           const std::string& target_spec);

}  // namespace handeye::app
