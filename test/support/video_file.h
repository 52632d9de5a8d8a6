#pragma once

#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "handeye/vision/image.h"

namespace handeye::test {

/// Writes `frames` (all of one size) to `path` as an MJPEG AVI at `fps` through OpenCV's FFmpeg
/// backend (OpenCV's own MJPEG writer corrupts grey frames), as colour frames of equal R, G, B.
inline void WriteVideo(const std::string& path, const std::vector<vision::GrayImage>& frames,
                       double fps) {
  REQUIRE_FALSE(frames.empty());
  cv::VideoWriter writer(path, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps,
                         cv::Size(frames.front().width, frames.front().height), true);
  REQUIRE(writer.isOpened());
  cv::Mat bgr;
  for (const vision::GrayImage& f : frames) {
    const cv::Mat grey(f.height, f.width, CV_8UC1, const_cast<uint8_t*>(f.pixels.data()));
    cv::Mat channels[] = {grey, grey, grey};
    cv::merge(channels, 3, bgr);
    writer.write(bgr);
  }
  writer.release();
}

}  // namespace handeye::test
