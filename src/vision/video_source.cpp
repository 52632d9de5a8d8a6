#include "handeye/vision/video_source.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <system_error>
#include <thread>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

namespace handeye::vision {

namespace {

constexpr const char* kVideoPrefix = "video:";
constexpr const char* kV4l2Prefix = "v4l2:";
constexpr double kDefaultFps = 30.0;

bool StartsWith(const std::string& text, const char* prefix) {
  return text.compare(0, std::strlen(prefix), prefix) == 0;
}

}  // namespace

VideoSourceSpec VideoSourceSpec::Parse(const std::string& text) {
  VideoSourceSpec spec;
  if (StartsWith(text, kVideoPrefix)) {
    spec.kind = Kind::kVideoFile;
    spec.path = text.substr(std::strlen(kVideoPrefix));
  } else if (StartsWith(text, kV4l2Prefix)) {
    spec.kind = Kind::kV4l2;
    spec.path = text.substr(std::strlen(kV4l2Prefix));
  } else {
    throw std::invalid_argument("'" + text + "' is not a video source: use video:FILE or v4l2:DEVICE");
  }
  if (spec.path.empty()) throw std::invalid_argument("'" + text + "' names no file or device");
  return spec;
}

std::string VideoSourceSpec::ToString() const {
  return (kind == Kind::kVideoFile ? kVideoPrefix : kV4l2Prefix) + path;
}

struct VideoSource::Capture {
  cv::VideoCapture capture;
  cv::Mat frame;
};

VideoSource::VideoSource(const VideoSourceSpec& spec, bool paced)
    : spec_(spec), paced_(paced), capture_(std::make_unique<Capture>()) {
  const std::string what = spec_.ToString();
  // Checked here so that the message says what is wrong, which OpenCV's failed open does not.
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(spec_.path, ec);
  if (ec || !std::filesystem::exists(status)) {
    throw VideoSourceError(what + ": no such " + (spec_.kind == VideoSourceSpec::Kind::kV4l2 ? "device" : "file"));
  }
  if (spec_.kind == VideoSourceSpec::Kind::kV4l2) {
    if (!std::filesystem::is_character_file(status)) {
      throw VideoSourceError(what + ": not a character device (a V4L2 device is a node such as /dev/video0)");
    }
    capture_->capture.open(spec_.path, cv::CAP_V4L2);
  } else {
    if (!std::filesystem::is_regular_file(status)) throw VideoSourceError(what + ": not a regular file");
    capture_->capture.open(spec_.path, cv::CAP_FFMPEG);
  }
  if (!capture_->capture.isOpened()) {
    throw VideoSourceError(what + ": OpenCV cannot open it as " +
                           (spec_.kind == VideoSourceSpec::Kind::kV4l2 ? "a V4L2 capture device" : "a video"));
  }
  width_ = static_cast<int>(capture_->capture.get(cv::CAP_PROP_FRAME_WIDTH));
  height_ = static_cast<int>(capture_->capture.get(cv::CAP_PROP_FRAME_HEIGHT));
  const double fps = capture_->capture.get(cv::CAP_PROP_FPS);
  fps_ = std::isfinite(fps) && fps > 0.0 ? fps : 0.0;
  if (width_ <= 0 || height_ <= 0) throw VideoSourceError(what + ": holds no video stream");
}

VideoSource::~VideoSource() = default;

bool VideoSource::Read(GrayImage* out) {
  if (!end_reason_.empty()) return false;
  const std::string what = spec_.ToString();
  if (paced_ && spec_.kind == VideoSourceSpec::Kind::kVideoFile) {
    if (frames_read_ == 0) start_ = std::chrono::steady_clock::now();
    const double period_s = 1.0 / (fps_ > 0.0 ? fps_ : kDefaultFps);
    std::this_thread::sleep_until(
        start_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                     std::chrono::duration<double>(static_cast<double>(frames_read_) * period_s)));
  }
  bool got = false;
  try {
    got = capture_->capture.read(capture_->frame);
  } catch (const cv::Exception& e) {
    end_reason_ = what + ": reading frame " + std::to_string(frames_read_) + " failed: " + e.what();
    return false;
  }
  if (!got || capture_->frame.empty()) {
    end_reason_ = spec_.kind == VideoSourceSpec::Kind::kVideoFile
                      ? what + ": end of the file after " + std::to_string(frames_read_) + " frames"
                      : what + ": the device stopped delivering frames after " + std::to_string(frames_read_);
    return false;
  }
  const cv::Mat& frame = capture_->frame;
  if (frame.depth() != CV_8U) {
    end_reason_ = what + ": frame " + std::to_string(frames_read_) + " is not 8-bit";
    return false;
  }
  out->width = frame.cols;
  out->height = frame.rows;
  out->pixels.resize(static_cast<size_t>(frame.cols) * static_cast<size_t>(frame.rows));
  cv::Mat gray(frame.rows, frame.cols, CV_8UC1, out->pixels.data());
  switch (frame.channels()) {
    case 1: frame.copyTo(gray); break;
    case 3: cv::cvtColor(frame, gray, cv::COLOR_BGR2GRAY); break;
    case 4: cv::cvtColor(frame, gray, cv::COLOR_BGRA2GRAY); break;
    default:
      end_reason_ = what + ": frame " + std::to_string(frames_read_) + " has " +
                    std::to_string(frame.channels()) + " channels";
      return false;
  }
  ++frames_read_;
  return true;
}

}  // namespace handeye::vision
