#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "handeye/core/error.h"
#include "handeye/vision/image.h"

namespace handeye::vision {

/// Where a VideoSource reads its frames from.
struct VideoSourceSpec {
  enum class Kind {
    kVideoFile,  ///< a video file (any container and codec OpenCV's FFmpeg backend reads)
    kV4l2,       ///< a V4L2 capture device such as /dev/video0
  };
  Kind kind = Kind::kVideoFile;
  std::string path;  ///< the file or the device node

  /// "video:PATH" or "v4l2:DEVICE". Throws std::invalid_argument naming the text when it is
  /// neither or the path is empty.
  static VideoSourceSpec Parse(const std::string& text);
  /// The form Parse reads.
  std::string ToString() const;
};

/// The video source cannot be opened or fails while reading; what() names the file or the
/// device; kind() is ErrorKind::kIo.
class VideoSourceError : public Error {
 public:
  explicit VideoSourceError(const std::string& message) : Error(ErrorKind::kIo, message) {}
};

/// Frames from a video file or a V4L2 device through OpenCV's capture (FFmpeg for files, V4L2
/// for devices), converted to grey. A file is read at its own frame rate by default, as a
/// camera would deliver it (the first frame at once, frame k at k / fps after it), so that the
/// frames are stamped on capture like a live camera's; a device's Read blocks until the
/// driver has the next frame. Not thread-safe: one reader.
class VideoSource {
 public:
  /// Opens the source. `paced` false reads a file as fast as it decodes (tests, offline use);
  /// devices are always paced by the driver. Throws VideoSourceError naming the path when it
  /// cannot be opened or holds no video stream.
  explicit VideoSource(const VideoSourceSpec& spec, bool paced = true);
  ~VideoSource();
  VideoSource(const VideoSource&) = delete;
  VideoSource& operator=(const VideoSource&) = delete;

  /// The next frame into `out` (its storage reused). Returns false at the end of a file or
  /// when a device stops delivering (unplugged, or its driver failing): the source is then
  /// finished for good, and end_reason() says why.
  bool Read(GrayImage* out);

  const VideoSourceSpec& spec() const { return spec_; }
  int width() const { return width_; }
  int height() const { return height_; }
  /// Frames per second the source reports; 0 when it reports none (a file is then paced at
  /// 30 fps).
  double fps() const { return fps_; }
  int64_t frames_read() const { return frames_read_; }
  /// Empty while frames come; then "end of the file after N frames" or what failed.
  const std::string& end_reason() const { return end_reason_; }

 private:
  struct Capture;
  VideoSourceSpec spec_;
  bool paced_;
  std::unique_ptr<Capture> capture_;
  int width_ = 0;
  int height_ = 0;
  double fps_ = 0.0;
  int64_t frames_read_ = 0;
  std::chrono::steady_clock::time_point start_;
  std::string end_reason_;
};

}  // namespace handeye::vision
