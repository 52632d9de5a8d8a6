// Inside the vision module (vision_module.h): image files are read with OpenCV.

#include "image_stations.h"

#include <cmath>
#include <memory>
#include <regex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "handeye/io/atomic_file.h"
#include "handeye/io/pose_file.h"
#include "handeye/io/scenario_file.h"
#include "handeye/pipeline/station_taker.h"

namespace handeye::app {
namespace {

// The text of the first <tag>...</tag> in `xml`, or empty.
std::string XmlValue(const std::string& xml, const std::string& tag) {
  const std::regex re("<" + tag + ">\\s*([^<]*?)\\s*</" + tag + ">");
  std::smatch m;
  return std::regex_search(xml, m, re) ? m[1].str() : std::string();
}

// A ViSP camera file: the first <camera>, its image size and the model with distortion when
// it has one (ViSP writes both), otherwise the one without.
vision::CameraModel ParseVispCamera(const std::string& xml, const std::string& path) {
  std::vector<io::InputProblem> problems;
  auto number = [&](const std::string& text, const std::string& tag, double* out) {
    const std::string v = XmlValue(text, tag);
    char* end = nullptr;
    *out = std::strtod(v.c_str(), &end);
    if (v.empty() || end != v.c_str() + v.size() || !std::isfinite(*out)) {
      problems.push_back({path, 0, "ViSP camera: <" + tag + "> missing or not a number"});
    }
  };
  const size_t camera_at = xml.find("<camera>");
  const std::string camera = xml.substr(camera_at, xml.find("</camera>", camera_at) - camera_at);
  std::string model;
  std::string fallback;
  for (size_t at = camera.find("<model>"); at != std::string::npos;
       at = camera.find("<model>", at + 1)) {
    const std::string m = camera.substr(at, camera.find("</model>", at) - at);
    const std::string type = XmlValue(m, "type");
    if (type == "perspectiveProjWithDistortion") model = m;
    if (type == "perspectiveProjWithoutDistortion") fallback = m;
  }
  if (model.empty()) model = fallback;
  vision::CameraModel cam;
  double w = 0.0, h = 0.0;
  number(camera, "image_width", &w);
  number(camera, "image_height", &h);
  if (model.empty()) {
    problems.push_back({path, 0, "ViSP camera: no <model> of type perspectiveProjWithDistortion "
                                 "or perspectiveProjWithoutDistortion"});
  } else {
    number(model, "px", &cam.fx);
    number(model, "py", &cam.fy);
    number(model, "u0", &cam.cx);
    number(model, "v0", &cam.cy);
    if (XmlValue(model, "type") == "perspectiveProjWithDistortion") {
      number(model, "kud", &cam.distortion(0));
    }
  }
  if (!problems.empty()) throw io::InputError(problems);
  cam.width = static_cast<int>(w);
  cam.height = static_cast<int>(h);
  return cam;
}

// An OpenCV calibration file (the calibration sample's keys).
vision::CameraModel ParseOpenCvCamera(const std::string& path) {
  std::vector<io::InputProblem> problems;
  cv::FileStorage fs;
  try {
    fs.open(path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw io::InputError({{path, 0, std::string("not an OpenCV YAML/XML file: ") + e.what()}});
  }
  if (!fs.isOpened()) throw io::InputError({{path, 0, "cannot be read as OpenCV YAML/XML"}});
  vision::CameraModel cam;
  cv::Mat K, D;
  fs["camera_matrix"] >> K;
  fs["distortion_coefficients"] >> D;
  if (fs["image_width"].empty() || fs["image_height"].empty()) {
    problems.push_back({path, 0, "image_width and image_height are needed"});
  } else {
    fs["image_width"] >> cam.width;
    fs["image_height"] >> cam.height;
  }
  if (K.rows != 3 || K.cols != 3) {
    problems.push_back({path, 0, "camera_matrix must be 3x3"});
  } else {
    K.convertTo(K, CV_64F);
    cam.fx = K.at<double>(0, 0);
    cam.fy = K.at<double>(1, 1);
    cam.cx = K.at<double>(0, 2);
    cam.cy = K.at<double>(1, 2);
  }
  if (!D.empty()) {
    D.convertTo(D, CV_64F);
    const int n = static_cast<int>(D.total());
    if (n < 4) problems.push_back({path, 0, "distortion_coefficients needs at least 4 values"});
    for (int k = 0; k < std::min(n, 5); ++k) cam.distortion(k) = D.at<double>(k);
  }
  if (!problems.empty()) throw io::InputError(problems);
  return cam;
}

}  // namespace

vision::CameraModel ReadIntrinsics(const std::string& path) {
  const std::string text = io::ReadTextFile(path);
  vision::CameraModel cam = text.find("<camera>") != std::string::npos &&
                                    text.find("<model>") != std::string::npos
                                ? ParseVispCamera(text, path)
                                : ParseOpenCvCamera(path);
  try {
    cam.Validate();
  } catch (const std::invalid_argument& e) {
    throw io::InputError({{path, 0, std::string("intrinsics: ") + e.what()}});
  }
  return cam;
}

std::vector<ImageDetection> DetectInImages(const std::vector<std::string>& paths,
                                           const std::string& intrinsics_path,
                                           const std::string& target_spec) {
  const TargetSpec target = ParseTargetSpec(target_spec);
  const vision::CameraModel camera = ReadIntrinsics(intrinsics_path);
  // The daemon's front ends, with its default reprojection gate.
  const double gate_px = io::DaemonSettings().max_reprojection_px;
  std::unique_ptr<pipeline::FrontEnd> front_end;
  if (target.chessboard) {
    front_end = std::make_unique<pipeline::ChessboardFrontEnd>(*target.chessboard, camera, gate_px);
  } else {
    front_end = std::make_unique<pipeline::AprilTagFrontEnd>(*target.apriltag, camera, gate_px);
  }
  std::vector<ImageDetection> out;
  for (const std::string& path : paths) {
    ImageDetection d;
    d.path = path;
    const cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (image.empty()) {
      d.reason = "cannot be read as an image";
    } else {  // the front end refuses an image of another size than the camera's
      vision::GrayImage gray;
      gray.width = image.cols;
      gray.height = image.rows;
      gray.pixels.resize(static_cast<size_t>(image.cols) * static_cast<size_t>(image.rows));
      for (int y = 0; y < image.rows; ++y) {
        const uint8_t* row = image.ptr<uint8_t>(y);
        std::copy(row, row + image.cols, gray.pixels.begin() + static_cast<long>(y) * image.cols);
      }
      const pipeline::FrontEndObservation o = front_end->Observe(gray);
      d.found = o.found;
      d.reason = o.message;
      d.T_cam_target = o.T_cam_ref;
      d.reprojection_rms_px = o.reprojection_rms_px;
    }
    out.push_back(std::move(d));
  }
  return out;
}

}  // namespace handeye::app
