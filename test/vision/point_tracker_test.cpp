#include "handeye/vision/point_tracker.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <vector>

#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "handeye/vision/renderer.h"
#include "handeye/vision/tracking_yardstick.h"
#include "scene_fixtures.h"

namespace handeye::vision {
namespace {

// The frames' stamps: 30 frames a second.
constexpr int64_t kFramePeriodUs = 33'333;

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
  for (const Track& t : plain.Process(Turned(texture, {}), 0)) start[t.id] = t.pixel;
  anchored.Process(Turned(texture, {}), 0);
  anchored.Anchor();
  std::vector<double> plain_error, anchored_error;
  for (int k = 1; k <= 40; ++k) {
    const Similarity s{k * 0.5 * M_PI / 180.0, std::pow(1.005, k)};
    const GrayImage view = Turned(texture, s);
    const std::vector<Track>& p = plain.Process(view, k * kFramePeriodUs);
    anchored.Process(view, k * kFramePeriodUs);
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

// A tracker started on a texture's unshifted view, and the shifted views tracked after it.
class ShiftedViews {
 public:
  explicit ShiftedViews(int texture_seed) : texture_(Texture(texture_seed)) {
    first_ = tracker_.Process(View(texture_, 0.0, 0.0), 0);
    for (const Track& t : first_) start_[t.id] = t.pixel;
  }
  // Tracks the view shifted by `shift`, a frame after the last one: counts the first view's
  // tracks in it, and those more than 0.1 px from where the shift puts them.
  void Follow(const Eigen::Vector2d& shift) {
    for (const Track& t : tracker_.Process(View(texture_, shift.x(), shift.y()), Next())) {
      const auto it = start_.find(t.id);
      if (it == start_.end()) continue;  // detected later
      ++checked;
      off += (t.pixel - (it->second + shift)).norm() > 0.1;
    }
  }
  // Tracks an image that is not a view of the texture.
  void Show(const GrayImage& image) { tracker_.Process(image, Next()); }
  // A frame the camera dropped: the next one is stamped two frame periods after the last.
  void Drop() { Next(); }
  // How many of the first view's tracks are still there (their ids survive).
  int Survivors() const {
    int n = 0;
    for (const Track& t : tracker_.tracks()) n += start_.count(t.id) > 0;
    return n;
  }
  const std::vector<Track>& first() const { return first_; }
  const PointTracker& tracker() const { return tracker_; }

  int checked = 0, off = 0;

 private:
  int64_t Next() { return ++frame_ * kFramePeriodUs; }

  cv::Mat texture_;
  PointTracker tracker_;
  int64_t frame_ = 0;
  std::vector<Track> first_;
  std::map<int64_t, Eigen::Vector2d> start_;
};

TEST_CASE("tracked points follow the image's motion with their ids, within a tenth of a pixel",
          "[point_tracker]") {
  ShiftedViews views(3);
  REQUIRE(views.first().size() >= 250);
  // Ten frames, 1.3 px and 0.7 px a frame.
  for (int k = 1; k <= 10; ++k) views.Follow(k * Eigen::Vector2d(1.3, 0.7));
  INFO(views.checked << " track positions checked, " << views.off << " off by more than 0.1 px");
  CHECK(views.checked > 2000);
  CHECK(views.off <= views.checked / 1000);
  CHECK(views.Survivors() >= 0.9 * static_cast<double>(views.first().size()));
}

TEST_CASE("a motion that breaks the constant-velocity prediction loses no track: they are tracked again",
          "[point_tracker]") {
  ShiftedViews views(4);
  REQUIRE(views.first().size() >= 250);
  // Steady at (3, 1) px a frame (the prediction learns it), then the motion reverses (-9 px),
  // goes on at -6 px, stops, and goes on steadily again: each step from the
  // fifth to the ninth differs from the one before. Whole-pixel shifts, so that the views are
  // not blurred by their interpolation.
  const std::vector<double> xs = {3, 6, 9, 12, 15, 6, 0, 0, 3, 6, 9};
  int retracked_after_steady = 0, retracked_at_breaks = 0;
  for (size_t k = 0; k < xs.size(); ++k) {
    views.Follow(Eigen::Vector2d(xs[k], xs[k] / 3.0));
    const bool broken = k >= 5 && k <= 8;
    (broken ? retracked_at_breaks : retracked_after_steady) += views.tracker().last_frame().retracked;
  }
  INFO(views.checked << " positions checked, " << views.off << " off by more than 0.1 px; re-tracked at the breaks "
                     << retracked_at_breaks << ", elsewhere " << retracked_after_steady);
  CHECK(views.checked > 2000);
  CHECK(views.off <= views.checked / 1000);
  // Each break puts the points 3 to 12 px from their prediction: they were tracked again
  // through the whole pyramid, and survived; where the steps are steady, hardly any was.
  // (Trusting whatever the predicted pass found, 7 tracks ended 18 to 31 px off at the
  // reversal, past the forward-backward and patch checks.)
  CHECK(retracked_at_breaks >= 3 * 250);
  CHECK(retracked_after_steady <= 30);
  CHECK(views.Survivors() >= 0.9 * static_cast<double>(views.first().size()));
}

// A frame that decodes to garbage (a corrupt JPEG whose damage libjpeg cannot see, a flash)
// loses every track at once: it is held, gives no tracks, and the next frame goes on from the
// one before it, as after a dropped frame. A view that stays changed loses its tracks after
// two held frames.
TEST_CASE("a frame that loses most tracks at once is held, and the tracks go on after it", "[point_tracker]") {
  ShiftedViews views(6);
  const double first = static_cast<double>(views.first().size());
  REQUIRE(first >= 250);
  const Eigen::Vector2d step(2.0, 1.0);  // whole pixels: views not blurred by interpolation
  for (int k = 1; k <= 3; ++k) views.Follow(k * step);
  const GrayImage garbage = View(Texture(77), 0.0, 0.0);
  views.Show(garbage);
  CHECK(views.tracker().last_frame().held);
  CHECK(views.tracker().tracks().empty());
  views.Follow(5 * step);  // the 4th view is the garbage's place
  // The prediction spans the held frame: two steps, and hardly a track needs the pyramid.
  CHECK(views.tracker().last_frame().retracked <= 30);
  for (int k = 6; k <= 9; ++k) views.Follow(k * step);
  INFO(views.checked << " positions checked, " << views.off << " off by more than 0.1 px");
  CHECK_FALSE(views.tracker().last_frame().held);
  CHECK(views.checked > 2000);
  CHECK(views.off <= views.checked / 1000);
  CHECK(views.Survivors() >= 0.9 * first);
  for (int k = 0; k < 2; ++k) {
    views.Show(garbage);
    CHECK(views.tracker().last_frame().held);
  }
  views.Show(garbage);
  CHECK_FALSE(views.tracker().last_frame().held);
  CHECK(views.Survivors() <= 0.1 * first);
}

// A frame the camera dropped shows as a gap in the stamps: the prediction spans it, so the
// tracks after it stay on their short path through the pyramid. Stamped as if no frame were
// missing, the double step breaks the prediction and every track goes through the whole
// pyramid again (as a jerk of the arm does); so does a gap of more than 4 frame intervals (the
// stream paused: the motion may have changed).
TEST_CASE("a dropped frame, a gap in the stamps, is predicted across", "[point_tracker]") {
  const Eigen::Vector2d step(2.0, 1.0);  // whole pixels: views not blurred by interpolation
  struct Case {
    int dropped;      // frames the camera dropped
    bool gap_shown;   // in the stamps
    int retracked = 0, predicted = 0;
  };
  std::vector<Case> cases = {{1, true}, {1, false}, {5, true}};
  for (Case& c : cases) {
    ShiftedViews views(7);
    REQUIRE(views.first().size() >= 250);
    for (int k = 1; k <= 3; ++k) views.Follow(k * step);
    if (c.gap_shown) {
      for (int d = 0; d < c.dropped; ++d) views.Drop();
    }
    int k = 4 + c.dropped;  // the views in between were dropped
    views.Follow(k * step);
    c.retracked = views.tracker().last_frame().retracked;
    c.predicted = views.tracker().last_frame().predicted;
    for (int more = 0; more < 3; ++more) views.Follow(++k * step);
    INFO(c.dropped << " dropped, gap " << (c.gap_shown ? "shown" : "hidden") << ": " << views.checked
                   << " positions checked, " << views.off << " off by more than 0.1 px");
    CHECK(views.checked > 1500);
    CHECK(views.off <= views.checked / 1000);
    CHECK(views.Survivors() >= 0.9 * static_cast<double>(views.first().size()));
  }
  INFO("re-tracked and predicted after the gap: " << cases[0].retracked << ", " << cases[0].predicted
                                                 << " with one frame dropped; " << cases[1].retracked << ", "
                                                 << cases[1].predicted << " with it hidden from the stamps; "
                                                 << cases[2].retracked << ", " << cases[2].predicted << " with five dropped");
  CHECK(cases[0].retracked <= 30);
  CHECK(cases[0].predicted >= 220);
  CHECK(cases[1].retracked >= 200);
  CHECK(cases[1].predicted <= 30);
  CHECK(cases[2].predicted == 0);  // no prediction over the long gap: the whole pyramid
}

// After a detection a third or more of the tracks are new: they have no step to predict
// from and go through the whole pyramid, but they do not mark the frame's prediction as broken,
// so the predicted tracks stay on their short path (counting the new ones sent every track of
// such a frame through the whole pyramid: the tracking benchmark's p99 frames).
TEST_CASE("the frame after a detection tracks only its new tracks through the whole pyramid", "[point_tracker]") {
  const cv::Mat texture = Texture(5), other = Texture(99);
  // The view shifted by x, its left half (an occluding object that came in) `other` shifted by
  // x_other when given.
  auto view = [&](double x, std::optional<double> x_other) {
    GrayImage g = View(texture, x, 0.0);
    if (!x_other) return g;
    const GrayImage o = View(other, *x_other, 0.0);
    for (int y = 0; y < 480; ++y) {
      for (int c = 0; c < 320; ++c) g.pixels[static_cast<size_t>(y * 640 + c)] = o.pixels[static_cast<size_t>(y * 640 + c)];
    }
    return g;
  };
  PointTracker tracker{PointTrackerOptions{}};
  for (int k = 0; k < 3; ++k) tracker.Process(view(k, std::nullopt), k * kFramePeriodUs);  // 1 px a frame, learnt
  // The left half's tracks lost, new ones found there.
  const std::vector<Track> before = tracker.Process(view(3, 0.0), 3 * kFramePeriodUs);
  const int detected = tracker.last_frame().detected;
  INFO("detected " << detected << " of " << before.size());
  REQUIRE(detected >= static_cast<int>(before.size()) / 3);
  std::map<int64_t, Eigen::Vector2d> start;
  for (const Track& t : before) start[t.id] = t.pixel;
  const std::vector<Track>& tracks = tracker.Process(view(4, 1.0), 4 * kFramePeriodUs);  // both halves on by 1 px
  const TrackerFrameStats& stats = tracker.last_frame();
  INFO("re-tracked " << stats.retracked);
  CHECK(stats.retracked >= detected * 9 / 10);
  CHECK(stats.retracked <= detected + 10);
  int off = 0, carried = 0;
  for (const Track& t : tracks) {
    const auto it = start.find(t.id);
    if (it == start.end()) continue;
    ++carried;
    // The seam between the halves stays at x = 320 while both textures move: a window across
    // it sees no rigid motion.
    if (std::abs(it->second.x() - 320.0) < 15.0) continue;
    off += (t.pixel - (it->second + Eigen::Vector2d(1.0, 0.0))).norm() > 0.1;
  }
  CHECK(carried >= 0.85 * static_cast<double>(before.size()));
  CHECK(off == 0);
}

TEST_CASE("a point whose patch changes is dropped by the forward-backward check, and new ones "
          "fill the image",
          "[point_tracker]") {
  const cv::Mat texture = Texture(5);
  PointTrackerOptions options;
  PointTracker tracker(options);
  const std::vector<Track> first = tracker.Process(View(texture, 0.0, 0.0), 0);
  // The next frame: the same view with its left half replaced by another texture (an
  // occluding object): no point there can be followed honestly.
  GrayImage next = View(texture, 0.5, 0.0);
  const GrayImage other = View(Texture(99), 0.0, 0.0);
  for (int y = 0; y < 480; ++y) {
    for (int x = 0; x < 320; ++x) next.pixels[static_cast<size_t>(y * 640 + x)] = other.pixels[static_cast<size_t>(y * 640 + x)];
  }
  std::map<int64_t, Eigen::Vector2d> start;
  for (const Track& t : first) start[t.id] = t.pixel;
  const std::vector<Track>& tracks = tracker.Process(next, kFramePeriodUs);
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
  tracker.Process(frame, 0);
  const std::vector<Track> tracks = tracker.Process(frame, kFramePeriodUs);
  INFO(tracks.size() << " tracks");
  CHECK(tracks.size() >= 12);
  CHECK(outside(tracks) == 0);
  // Without the floor the noise is tracked: the test can tell.
  PointTrackerOptions no_floor;
  no_floor.min_corner_strength = 0.0;
  PointTracker plain(no_floor);
  plain.Process(frame, 0);
  CHECK(outside(plain.Process(frame, kFramePeriodUs)) > 20);
}

// Tracks through rendered frames of `scene` seen from `poses`: every step of a track carried
// from one frame to the next against the truth (the point its last pixel's ray meets, where
// it projects now; steps whose point is hidden are not counted).
struct Steps {
  int checked = 0;  // steps with a visible true endpoint
  int off = 0;      // of them, more than 1 px from it
  int dropped = 0;  // tracks the parallax check dropped
};
Steps TrackAgainstTruth(const Scene& scene, const CameraModel& camera, const std::vector<Eigen::Isometry3d>& poses,
                        const std::vector<GrayImage>& frames, const PointTrackerOptions& options) {
  PointTracker tracker(options);
  Steps steps;
  std::map<int64_t, Eigen::Vector2d> before;
  for (size_t k = 0; k < frames.size(); ++k) {
    std::map<int64_t, Eigen::Vector2d> now;
    for (const Track& t : tracker.Process(frames[k], static_cast<int64_t>(k) * kFramePeriodUs)) {
      now[t.id] = t.pixel;
      const auto it = before.find(t.id);
      if (it == before.end()) continue;
      Eigen::Vector3d p_cam;
      if (!test::RayCast(scene, poses[k - 1], Unproject(camera, it->second), &p_cam)) continue;
      const Eigen::Vector3d p_now = poses[k] * poses[k - 1].inverse() * p_cam;
      Eigen::Vector3d seen;
      if (!(p_now.z() > 0.0) || !test::RayCast(scene, poses[k], p_now / p_now.z(), &seen) ||
          (seen - p_now).norm() > 1e-4) {
        continue;
      }
      ++steps.checked;
      steps.off += (Project(camera, p_now) - t.pixel).norm() > 1.0;
    }
    steps.dropped += tracker.last_frame().parallax;
    before.swap(now);
  }
  return steps;
}

// The camera swinging about a point 0.6 m ahead, about 1 degree a frame, and moving.
std::vector<Eigen::Isometry3d> Swing(int frames) {
  std::vector<Eigen::Isometry3d> poses;
  for (int k = 0; k < frames; ++k) {
    const double phase = 0.05 * k;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = test::Tilt(0.3 * std::sin(phase), 0.45 * std::sin(0.7 * phase), 0.2 * std::sin(0.3 * phase));
    T.translation() = Eigen::Vector3d(0.0, 0.0, 0.6 + 0.1 * std::sin(phase));
    poses.push_back(T);
  }
  return poses;
}

// `scene` rendered along Swing(120) (the noise seeded from `seed`) and tracked three ways: without
// the parallax check, with it, and with its threshold set but no camera.
struct ThreeWays {
  Steps plain, checked, no_camera;
};
ThreeWays TrackThreeWays(const Scene& scene, const RenderOptions& render, uint64_t seed) {
  const CameraModel camera = test::DistortedCamera();
  const Renderer renderer(camera, render);
  const std::vector<Eigen::Isometry3d> poses = Swing(120);
  std::vector<GrayImage> frames;
  for (size_t k = 0; k < poses.size(); ++k) frames.push_back(renderer.Render(scene, poses[k], seed + k));
  PointTrackerOptions without;
  without.max_parallax_px = 0.0;
  PointTrackerOptions with;
  with.camera = camera;
  return {TrackAgainstTruth(scene, camera, poses, frames, without), TrackAgainstTruth(scene, camera, poses, frames, with),
          TrackAgainstTruth(scene, camera, poses, frames, PointTrackerOptions{})};
}

RenderOptions Supersampled() {
  RenderOptions render;
  render.supersampling = 2;
  return render;
}

TEST_CASE("the parallax check drops the tracks that slide along occluding edges, and keeps the rest",
          "[point_tracker]") {
  // A textured wall 0.4 m behind six textured boxes; the camera swings over them.
  Scene scene;
  TexturedQuad wall{Eigen::Isometry3d::Identity(), 2.4, 1.8, std::make_shared<vision::Texture>(MakeRandomTexture(512, 512, 1))};
  wall.T_ref_quad.translation() = Eigen::Vector3d(-1.2, -0.9, 0.4);
  scene.quads.push_back(wall);
  const Eigen::Vector3d centres[] = {{-0.2, -0.1, 0.05}, {0.25, 0.05, 0.02}, {0.1, 0.25, -0.05}, {-0.15, 0.2, 0.1},
                                     {0.05, -0.05, 0.0}, {0.3, -0.15, 0.05}};
  for (int k = 0; k < 6; ++k) {
    Eigen::Isometry3d T_ref_box = Eigen::Isometry3d::Identity();
    T_ref_box.linear() = test::Tilt(0.9 - 0.3 * k, 0.2 + 0.25 * k, 0.3 * k);
    T_ref_box.translation() = centres[k];
    scene.AddBox(T_ref_box, Eigen::Vector3d(0.12, 0.10, 0.08), std::make_shared<vision::Texture>(MakeRandomTexture(256, 256, 10 + k)));
  }

  SECTION("the boxes before the wall") {
    const ThreeWays t = TrackThreeWays(scene, Supersampled(), 100);
    INFO("without the check: " << t.plain.off << " of " << t.plain.checked << " steps more than 1 px off; with it: "
                               << t.checked.off << " of " << t.checked.checked << ", " << t.checked.dropped
                               << " tracks dropped by it");
    // The scene has such tracks (else the test could not fail), and the check removes most of
    // them while the tracks it keeps stay nearly as many. Measured (2026-12-18, with the
    // constant-velocity prediction): 22 of 27 738 steps more than 1 px off without it, 5 of
    // 28 594 with it (18 tracks dropped); from a standing start at every frame (before the
    // prediction) 41 of 27 828 without it, 5 of 28 621 with it.
    REQUIRE(t.plain.off >= 15);
    CHECK(t.plain.dropped == 0);
    CHECK(t.checked.off * 4 <= t.plain.off);
    CHECK(t.checked.checked >= 0.95 * t.plain.checked);
    CHECK(t.checked.dropped <= 3 * t.plain.off);  // it drops about as many as there were bad tracks
    // Without a camera the check is off whatever max_parallax_px says.
    CHECK(t.no_camera.off == t.plain.off);
    CHECK(t.no_camera.dropped == 0);
  }

  SECTION("a noisier image: the check does not drop the tracks for their noise") {
    RenderOptions noisy = Supersampled();
    noisy.noise_sigma = 12.0;
    const ThreeWays t = TrackThreeWays(scene, noisy, 300);
    INFO("noise 12: without the check " << t.plain.off << " of " << t.plain.checked << " steps off; with it "
                                         << t.checked.off << " of " << t.checked.checked << ", " << t.checked.dropped
                                         << " dropped");
    // Measured (2026-12-18): 0 of 24 489 off without, 0 of 24 504 with it, 5 dropped.
    CHECK(t.plain.checked > 10000);
    CHECK(t.checked.dropped * 1000 <= t.checked.checked);
    CHECK(t.checked.off <= t.plain.off);
  }

  SECTION("a plane alone, every track on it: the check drops next to nothing") {
    Scene plane;
    plane.quads.push_back(wall);
    const Steps flat = TrackThreeWays(plane, Supersampled(), 200).checked;
    INFO(flat.dropped << " dropped of " << flat.checked << " steps; " << flat.off << " more than 1 px off");
    CHECK(flat.checked > 10000);
    CHECK(flat.dropped * 1000 <= flat.checked);
    CHECK(flat.off == 0);
  }
}

TEST_CASE("the parallax check works on scattered depths with no plane in the scene", "[point_tracker]") {
  // Forty small textured cards at depths from 0.25 to 0.85 m before a plain background.
  Scene scene;
  uint64_t state = 7;
  auto uniform = [&state](double lo, double hi) {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return lo + (hi - lo) * static_cast<double>(state >> 11) / 9007199254740992.0;
  };
  for (int k = 0; k < 40; ++k) {
    TexturedQuad card{Eigen::Isometry3d::Identity(), 0.07, 0.07,
                      std::make_shared<vision::Texture>(MakeRandomTexture(128, 128, 50 + static_cast<uint64_t>(k)))};
    card.T_ref_quad.linear() = test::Tilt(uniform(-0.5, 0.5), uniform(-0.5, 0.5), uniform(-1.0, 1.0));
    card.T_ref_quad.translation() = Eigen::Vector3d(uniform(-0.35, 0.3), uniform(-0.28, 0.22), uniform(-0.35, 0.25));
    scene.quads.push_back(card);
  }
  const ThreeWays t = TrackThreeWays(scene, Supersampled(), 400);
  INFO("without the check " << t.plain.off << " of " << t.plain.checked << " steps more than 1 px off; with it "
                             << t.checked.off << " of " << t.checked.checked << ", " << t.checked.dropped << " dropped");
  // The homography fitted to the tracks near its plane is then no plane's, and the parallax
  // lines miss the epipole by more; measured (2026-12-18): 28 of 26 996 steps off without the
  // check, 5 of 28 618 with it, 121 tracks dropped (0.4 % of the steps).
  REQUIRE(t.plain.off >= 10);
  CHECK(t.checked.off * 3 <= t.plain.off);
  CHECK(t.checked.dropped * 100 <= t.checked.checked);
  CHECK(t.checked.checked >= 0.95 * t.plain.checked);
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
  o = {};
  o.max_parallax_px = std::nan("");
  CHECK_THROWS_WITH(PointTracker(o), Catch::Contains("max_parallax_px"));
  o = {};
  o.camera = CameraModel{};
  o.camera->fx = -610.0;
  CHECK_THROWS_WITH(PointTracker(o), Catch::Contains("point tracker: camera:"));
  PointTracker tracker;
  GrayImage bad{640, 480, std::vector<uint8_t>(100)};
  CHECK_THROWS_WITH(tracker.Process(bad, 0), Catch::Contains("image 640x480 with 100 pixels"));
  // A flat image: nothing to track, no crash; then a textured one starts the tracks.
  CHECK(tracker.Process(GrayImage{640, 480, std::vector<uint8_t>(640 * 480, 128)}, 0).empty());
  const cv::Mat texture = Texture(1);
  const size_t started = tracker.Process(View(texture, 0, 0), kFramePeriodUs).size();
  CHECK(started > 100);
  // Time going backwards, or standing still: refused, and the tracks are as they were.
  tracker.Process(View(texture, 1, 0), 2 * kFramePeriodUs);
  const std::vector<Track> kept = tracker.tracks();
  const TrackerFrameStats stats = tracker.last_frame();
  for (const int64_t stamp : {2 * kFramePeriodUs, kFramePeriodUs}) {
    CHECK_THROWS_WITH(tracker.Process(View(texture, 2, 0), stamp),
                      Catch::Contains("image stamp " + std::to_string(stamp) + " us is not after the last image's, " +
                                      std::to_string(2 * kFramePeriodUs) + " us"));
  }
  REQUIRE(tracker.tracks().size() == kept.size());
  for (size_t k = 0; k < kept.size(); ++k) CHECK(tracker.tracks()[k].pixel == kept[k].pixel);
  CHECK(tracker.last_frame().tracked == stats.tracked);
  CHECK(tracker.last_frame().retracked == stats.retracked);
  CHECK(tracker.last_frame().detected == stats.detected);
  // The stream goes on; after Reset any stamp starts afresh.
  CHECK(tracker.Process(View(texture, 2, 0), 3 * kFramePeriodUs).size() >= kept.size() * 9 / 10);
  CHECK(tracker.last_frame().retracked <= 10);
  tracker.Reset();
  CHECK(tracker.Process(View(texture, 2, 0), 0).size() > 100);
}

TEST_CASE("the tracking yardstick times OpenCV's defaults on the frames given, and refuses what it cannot time",
          "[point_tracker]") {
  const cv::Mat texture = Texture(12);
  std::vector<GrayImage> frames;
  for (int k = 0; k < 6; ++k) frames.push_back(View(texture, 0.7 * k, -0.4 * k));
  const double ms = OpenCvTrackingMs(frames, PointTrackerOptions{});
  CHECK(std::isfinite(ms));
  CHECK(ms > 0.0);
  CHECK_THROWS_WITH(OpenCvTrackingMs({frames.front()}, PointTrackerOptions{}), Catch::Contains("fewer than two frames"));
  const std::vector<GrayImage> flat(3, GrayImage{640, 480, std::vector<uint8_t>(640 * 480, 128)});
  CHECK_THROWS_WITH(OpenCvTrackingMs(flat, PointTrackerOptions{}), Catch::Contains("no features to track"));
}

}  // namespace
}  // namespace handeye::vision
