#include "handeye/vision/tracking_yardstick.h"

#include <time.h>

#include <algorithm>
#include <stdexcept>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace handeye::vision {
namespace {

cv::Mat Wrap(const GrayImage& g) {
  return cv::Mat(g.height, g.width, CV_8UC1, const_cast<uint8_t*>(g.pixels.data()));
}

}  // namespace

double ThreadCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

double OpenCvTrackingMs(const std::vector<GrayImage>& frames, const PointTrackerOptions& corners) {
  if (frames.size() < 2) throw std::invalid_argument("OpenCvTrackingMs: fewer than two frames");
  struct OneThread {  // OpenCV's own threads off while timing, restored however this returns
    int threads = cv::getNumThreads();
    OneThread() { cv::setNumThreads(0); }
    ~OneThread() { cv::setNumThreads(threads); }
  } one_thread;
  std::vector<double> ms;
  std::vector<cv::Point2f> points, next, fresh;
  std::vector<uchar> status;
  std::vector<float> error;
  for (size_t k = 0; k < frames.size(); ++k) {
    const cv::Mat frame = Wrap(frames[k]);
    if (k > 0 && !points.empty()) {
      const double start = ThreadCpuMs();
      cv::calcOpticalFlowPyrLK(Wrap(frames[k - 1]), frame, points, next, status, error);
      ms.push_back(ThreadCpuMs() - start);
      const cv::Rect2f inside(0.0F, 0.0F, static_cast<float>(frame.cols), static_cast<float>(frame.rows));
      std::vector<cv::Point2f> kept;
      for (size_t i = 0; i < points.size(); ++i) {
        if (status[i] && inside.contains(next[i])) kept.push_back(next[i]);
      }
      points.swap(kept);
    }
    if (static_cast<int>(points.size()) < corners.min_tracks) {
      cv::Mat mask(frame.size(), CV_8UC1, cv::Scalar(255));
      for (const cv::Point2f& p : points) {
        cv::circle(mask, p, static_cast<int>(corners.min_distance_px), cv::Scalar(0), cv::FILLED);
      }
      cv::goodFeaturesToTrack(frame, fresh, corners.max_tracks - static_cast<int>(points.size()),
                              corners.quality, corners.min_distance_px, mask);
      points.insert(points.end(), fresh.begin(), fresh.end());
    }
  }
  if (ms.empty()) throw std::invalid_argument("OpenCvTrackingMs: no features to track in the frames");
  std::nth_element(ms.begin(), ms.begin() + static_cast<std::ptrdiff_t>(ms.size() / 2), ms.end());
  return ms[ms.size() / 2];
}

}  // namespace handeye::vision
