#include "handeye/vision/point_tracker.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

#include <Eigen/Geometry>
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

// The texture turned by `angle` and scaled by `scale` about the view's centre: texture point q
// (view coordinates at angle 0, scale 1) appears at Map(q).
struct Similarity {
  double angle = 0.0, scale = 1.0;
  Eigen::Vector2d Map(const Eigen::Vector2d& q) const {
    const Eigen::Vector2d c(319.5, 239.5);
    return c + scale * (Eigen::Rotation2Dd(angle) * (q - c));
  }
};

GrayImage Turned(const cv::Mat& texture, const Similarity& s) {
  // Forward map of view-at-rest pixels (texture offset by 100) to the turned view.
  const double a = s.scale * std::cos(s.angle), b = s.scale * std::sin(s.angle);
  const double cx = 319.5, cy = 239.5;
  cv::Mat warp = (cv::Mat_<double>(2, 3) << a, -b, cx - a * (cx + 100.0) + b * (cy + 100.0) , b, a,
                  cy - b * (cx + 100.0) - a * (cy + 100.0));
  cv::Mat view;
  cv::warpAffine(texture, view, warp, cv::Size(640, 480), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return GrayImage{640, 480, std::vector<uint8_t>(view.datastart, view.dataend)};
}

TEST_CASE("Anchor takes the tracks back to where their first view's patch lies: no drift as the view turns and zooms",
          "[point_tracker]") {
  const cv::Mat texture = Texture(5);
  // 40 frames turning 0.5 deg and zooming 0.5 % a frame (a translation-only window drifts as
  // its patch turns and grows); a keyframe every 5 frames.
  PointTracker plain, anchored;
  std::map<int64_t, Eigen::Vector2d> start;
  for (const Track& t : plain.Process(Turned(texture, {}))) start[t.id] = t.pixel;
  anchored.Process(Turned(texture, {}));
  anchored.Anchor();
  std::vector<double> plain_error, anchored_error;
  for (int k = 1; k <= 40; ++k) {
    const Similarity s{k * 0.5 * M_PI / 180.0, std::pow(1.005, k)};
    const GrayImage view = Turned(texture, s);
    const std::vector<Track>& p = plain.Process(view);
    anchored.Process(view);
    if (k % 5 != 0) continue;
    const std::vector<Track>& a = anchored.Anchor();
    // Both trackers detect the same features in the first view: the same ids.
    for (const auto& [tracks, errors] : {std::make_pair(&p, &plain_error), std::make_pair(&a, &anchored_error)}) {
      for (const Track& t : *tracks) {
        const auto it = start.find(t.id);
        if (it != start.end()) errors->push_back((t.pixel - s.Map(it->second)).norm());
      }
    }
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 1e9 : v[v.size() / 2];
  };
  INFO("frame to frame: " << plain_error.size() << " positions, median " << median(plain_error)
                          << " px; anchored: " << anchored_error.size() << ", median " << median(anchored_error) << " px");
  REQUIRE(anchored_error.size() > 1000);
  // Measured (2026-12-17): 0.41 px from frame to frame, 0.044 px anchored.
  CHECK(median(anchored_error) < 0.08);
  CHECK(median(anchored_error) < 0.25 * median(plain_error));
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

TEST_CASE("no features are detected on a plain region's noise, however few the textured ones",
          "[point_tracker]") {
  // A small chessboard in the middle of a plain grey image, with noise of 2 grey levels
  // everywhere: good features' quality is relative to the strongest corner left outside the
  // tracks, so once the board's corners are tracked only the floor keeps the plain region's
  // noise out.
  cv::Mat image(480, 640, CV_32FC1, cv::Scalar(160));
  for (int row = 0; row < 4; ++row) {
    for (int col = 0; col < 5; ++col) {
      if ((row + col) % 2 == 0) image(cv::Rect(245 + 30 * col, 180 + 30 * row, 30, 30)).setTo(40);
    }
  }
  cv::GaussianBlur(image, image, cv::Size(0, 0), 0.8);
  cv::Mat noise(480, 640, CV_32FC1);
  cv::RNG rng(11);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 2.0);
  image += noise;
  cv::Mat bytes;
  image.convertTo(bytes, CV_8UC1);
  const GrayImage frame{640, 480, std::vector<uint8_t>(bytes.datastart, bytes.dataend)};
  auto outside = [](const std::vector<Track>& tracks) {
    int n = 0;
    for (const Track& t : tracks) {
      n += t.pixel.x() < 240 || t.pixel.x() > 400 || t.pixel.y() < 175 || t.pixel.y() > 305;
    }
    return n;
  };
  // The second frame detects again (fewer than min_tracks), with the board's corners covered.
  PointTracker tracker;
  tracker.Process(frame);
  const std::vector<Track> tracks = tracker.Process(frame);
  INFO(tracks.size() << " tracks");
  CHECK(tracks.size() >= 12);
  CHECK(outside(tracks) == 0);
  // Without the floor the noise is tracked: the test can tell.
  PointTrackerOptions no_floor;
  no_floor.min_corner_strength = 0.0;
  PointTracker plain(no_floor);
  plain.Process(frame);
  CHECK(outside(plain.Process(frame)) > 20);
}

TEST_CASE("the point tracker refuses bad options and bad images", "[point_tracker]") {
  PointTrackerOptions o;
  o.min_tracks = o.max_tracks + 1;
  CHECK_THROWS_WITH(PointTracker(o), Catch::Contains("min_tracks"));
  o = {};
  o.max_forward_backward_px = std::nan("");
  CHECK_THROWS_WITH(PointTracker(o), Catch::Contains("max_forward_backward_px"));
  o = {};
  o.min_corner_strength = -1.0;
  CHECK_THROWS_WITH(PointTracker(o), Catch::Contains("min_corner_strength"));
  PointTracker tracker;
  GrayImage bad{640, 480, std::vector<uint8_t>(100)};
  CHECK_THROWS_WITH(tracker.Process(bad), Catch::Contains("image 640x480 with 100 pixels"));
  // A flat image: nothing to track, no crash; then a textured one starts the tracks.
  CHECK(tracker.Process(GrayImage{640, 480, std::vector<uint8_t>(640 * 480, 128)}).empty());
  CHECK(tracker.Process(View(Texture(1), 0, 0)).size() > 100);
}

}  // namespace
}  // namespace handeye::vision
