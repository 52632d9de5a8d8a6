#include "handeye/vision/point_tracker.h"

#include <cmath>
#include <map>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace handeye::vision {
namespace {

// A 640x480 texture (blurred noise, contrast stretched), seeded.
cv::Mat Texture(int seed) {
  cv::Mat noise(480 + 200, 640 + 200, CV_32FC1);
  cv::RNG rng(static_cast<uint64_t>(seed));
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 255.0);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.5);
  cv::normalize(noise, noise, 0, 255, cv::NORM_MINMAX);
  cv::Mat out;
  noise.convertTo(out, CV_8UC1);
  return out;
}

// The texture seen shifted by (dx, dy): pixel (x, y) of the view is texture (x + 100 - dx, y + 100 - dy),
// so that a texture point at view pixel p moves to p + (dx, dy).
GrayImage View(const cv::Mat& texture, double dx, double dy) {
  cv::Mat warp = (cv::Mat_<double>(2, 3) << 1, 0, dx - 100.0, 0, 1, dy - 100.0);
  cv::Mat view;
  cv::warpAffine(texture, view, warp, cv::Size(640, 480), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  GrayImage g{640, 480, std::vector<uint8_t>(view.datastart, view.dataend)};
  return g;
}

TEST_CASE("tracked points follow the image's motion with their ids, within a tenth of a pixel",
          "[point_tracker]") {
  const cv::Mat texture = Texture(3);
  PointTracker tracker;
  const std::vector<Track> first = tracker.Process(View(texture, 0.0, 0.0));
  REQUIRE(first.size() >= 250);
  std::map<int64_t, Eigen::Vector2d> start;
  for (const Track& t : first) start[t.id] = t.pixel;
  // Ten frames, 1.3 px and 0.7 px a frame.
  const Eigen::Vector2d step(1.3, 0.7);
  int checked = 0, off = 0;
  for (int k = 1; k <= 10; ++k) {
    const std::vector<Track>& tracks = tracker.Process(View(texture, k * step.x(), k * step.y()));
    for (const Track& t : tracks) {
      const auto it = start.find(t.id);
      if (it == start.end()) continue;  // detected later
      ++checked;
      off += (t.pixel - (it->second + k * step)).norm() > 0.1;
    }
  }
  INFO(checked << " track positions checked, " << off << " off by more than 0.1 px");
  CHECK(checked > 2000);
  CHECK(off <= checked / 1000);
  // The tracks that started are still there: ids survive.
  int survivors = 0;
  for (const Track& t : tracker.tracks()) survivors += start.count(t.id) > 0;
  CHECK(survivors >= 0.9 * static_cast<double>(first.size()));
}

TEST_CASE("a point whose patch changes is dropped by the forward-backward check, and new ones "
          "fill the image",
          "[point_tracker]") {
  const cv::Mat texture = Texture(5);
  PointTrackerOptions options;
  PointTracker tracker(options);
  const std::vector<Track> first = tracker.Process(View(texture, 0.0, 0.0));
  // The next frame: the same view with its left half replaced by another texture (an
  // occluding object): no point there can be followed honestly.
  GrayImage next = View(texture, 0.5, 0.0);
  const GrayImage other = View(Texture(99), 0.0, 0.0);
  for (int y = 0; y < 480; ++y) {
    for (int x = 0; x < 320; ++x) next.pixels[static_cast<size_t>(y * 640 + x)] = other.pixels[static_cast<size_t>(y * 640 + x)];
  }
  std::map<int64_t, Eigen::Vector2d> start;
  for (const Track& t : first) start[t.id] = t.pixel;
  const std::vector<Track>& tracks = tracker.Process(next);
  const TrackerFrameStats& stats = tracker.last_frame();
  INFO("tracked " << stats.tracked << ", lost " << stats.lost << ", forward-backward " << stats.forward_backward
                  << ", detected " << stats.detected);
  int kept_left = 0, wrong = 0;
  for (const Track& t : tracks) {
    const auto it = start.find(t.id);
    if (it == start.end()) continue;
    if (it->second.x() < 300) ++kept_left;
    wrong += (t.pixel - (it->second + Eigen::Vector2d(0.5, 0.0))).norm() > 1.0;
  }
  CHECK(wrong == 0);
  CHECK(kept_left <= 3);  // of about half the tracks
  CHECK(stats.forward_backward + stats.lost >= static_cast<int>(first.size()) / 3);
  // Below min_tracks, new features are found (in the changed half too).
  CHECK(stats.detected > 0);
  CHECK(static_cast<int>(tracks.size()) >= options.min_tracks);
  int64_t max_old = 0;
  for (const Track& t : first) max_old = std::max(max_old, t.id);
  for (const Track& t : tracks) {
    if (!start.count(t.id)) CHECK(t.id > max_old);  // fresh ids, never reused
  }
}

TEST_CASE("the point tracker refuses bad options and bad images", "[point_tracker]") {
  PointTrackerOptions o;
  o.min_tracks = o.max_tracks + 1;
  CHECK_THROWS_WITH(PointTracker(o), Catch::Contains("min_tracks"));
  o = {};
  o.max_forward_backward_px = std::nan("");
  CHECK_THROWS_WITH(PointTracker(o), Catch::Contains("max_forward_backward_px"));
  PointTracker tracker;
  GrayImage bad{640, 480, std::vector<uint8_t>(100)};
  CHECK_THROWS_WITH(tracker.Process(bad), Catch::Contains("image 640x480 with 100 pixels"));
  // A flat image: nothing to track, no crash; then a textured one starts the tracks.
  CHECK(tracker.Process(GrayImage{640, 480, std::vector<uint8_t>(640 * 480, 128)}).empty());
  CHECK(tracker.Process(View(Texture(1), 0, 0)).size() > 100);
}

}  // namespace
}  // namespace handeye::vision
