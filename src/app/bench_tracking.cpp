#include "bench_tracking.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "bench_render.h"
#include "handeye/io/scenario_file.h"
#include "handeye/vision/image_codec.h"
#include "handeye/vision/point_tracker.h"
#include "handeye/vision/renderer.h"
#include "handeye/vision/tracking_yardstick.h"

namespace handeye::app {
namespace {

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5))];
}

// The nearest scene point on the ray through `pixel` of a camera at T_cam_ref; nullopt when
// the ray meets nothing.
std::optional<Eigen::Vector3d> CastRay(const vision::Scene& scene, const vision::CameraModel& camera,
                                       const Eigen::Isometry3d& T_cam_ref, const Eigen::Vector2d& pixel) {
  const Eigen::Isometry3d T_ref_cam = T_cam_ref.inverse();
  const Eigen::Vector3d origin = T_ref_cam.translation();
  const Eigen::Vector3d dir = T_ref_cam.linear() * vision::Unproject(camera, pixel);
  double best = std::numeric_limits<double>::infinity();
  for (const vision::TexturedQuad& q : scene.quads) {
    const Eigen::Isometry3d T_quad_ref = q.T_ref_quad.inverse();
    const Eigen::Vector3d o = T_quad_ref * origin;
    const Eigen::Vector3d d = T_quad_ref.linear() * dir;
    if (std::abs(d.z()) < 1e-12) continue;
    if (!q.two_sided && !(o.z() < 0.0)) continue;  // seen only from its -z side
    const double t = -o.z() / d.z();
    if (!(t > 0.0) || t >= best) continue;
    const Eigen::Vector3d hit = o + t * d;
    if (hit.x() < 0.0 || hit.y() < 0.0 || hit.x() > q.size_x_m || hit.y() > q.size_y_m) continue;
    best = t;
  }
  if (!std::isfinite(best)) return std::nullopt;
  return origin + best * dir;
}

// Where the scene point behind `pixel` in frame a appears in frame b; nullopt when nothing is
// hit or it is hidden (or outside the image) in b.
std::optional<Eigen::Vector2d> TrueEndpoint(const vision::Scene& scene, const vision::CameraModel& camera,
                                            const Eigen::Isometry3d& T_a, const Eigen::Isometry3d& T_b,
                                            const Eigen::Vector2d& pixel) {
  const std::optional<Eigen::Vector3d> p = CastRay(scene, camera, T_a, pixel);
  if (!p) return std::nullopt;
  const Eigen::Vector3d c = T_b * *p;
  if (!(c.z() > 0.0)) return std::nullopt;
  const Eigen::Vector2d px = vision::Project(camera, c);
  if (px.x() < 0 || px.y() < 0 || px.x() > camera.width - 1 || px.y() > camera.height - 1) return std::nullopt;
  const std::optional<Eigen::Vector3d> seen = CastRay(scene, camera, T_b, px);
  if (!seen || (*seen - *p).norm() > 1e-4) return std::nullopt;  // occluded in b
  return px;
}

struct Accuracy {
  int64_t checked = 0;     // carried tracks with a visible true endpoint
  int64_t off_1px = 0;     // of them, farther than 1 px from it
  std::vector<double> errors;
  void Add(double e) {
    ++checked;
    off_1px += e > 1.0;
    errors.push_back(e);
  }
};

std::string Row(const std::string& what, const std::vector<double>& ms) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(2);
  os << "| " << what << " | " << ms.size() << " | " << Quantile(ms, 0.5) << " | " << Quantile(ms, 0.99)
     << " | " << (ms.empty() ? 0.0 : *std::max_element(ms.begin(), ms.end())) << " |\n";
  return os.str();
}

std::string AccuracyRow(const std::string& what, const Accuracy& a) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << "| " << what << " | " << a.checked << " | " << Quantile(a.errors, 0.5) << " | "
     << Quantile(a.errors, 0.99) << " | " << a.off_1px << " (" << std::setprecision(4)
     << (a.checked > 0 ? 100.0 * static_cast<double>(a.off_1px) / static_cast<double>(a.checked) : 0.0)
     << " %) |\n";
  return os.str();
}

// A keyframe every this many frames for the drift measurement (Anchor).
constexpr int kKeyframeEvery = 5;
// The frames' stamps: 30 frames a second.
constexpr int64_t kFramePeriodUs = 33'333;

// Each track's distance from the truth at keyframes, measured from the pixel where it was
// first seen, by age (frames since then).
struct Drift {
  std::map<int64_t, std::pair<int, Eigen::Vector2d>> first;  // id -> (frame, pixel)
  std::vector<double> by_age[3];  // 1-19, 20-49, 50 and more frames
  void Add(const vision::Scene& scene, const vision::CameraModel& camera, const std::vector<Eigen::Isometry3d>& poses,
           int k, const std::vector<vision::Track>& tracks) {
    for (const vision::Track& t : tracks) {
      const auto [it, fresh] = first.emplace(t.id, std::make_pair(k, t.pixel));
      if (fresh) continue;
      const int age = k - it->second.first;
      const std::optional<Eigen::Vector2d> truth =
          TrueEndpoint(scene, camera, poses[static_cast<size_t>(it->second.first)], poses[static_cast<size_t>(k)], it->second.second);
      if (truth) by_age[age < 20 ? 0 : age < 50 ? 1 : 2].push_back((*truth - t.pixel).norm());
    }
  }
};

std::string DriftRow(const std::string& what, const Drift& d) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << "| " << what;
  for (const std::vector<double>& v : d.by_age) os << " | " << v.size() << ": " << Quantile(v, 0.5) << " / " << Quantile(v, 0.9);
  os << " |\n";
  return os.str();
}

}  // namespace

void TrackingBenchOptions::Validate() const {
  if (frames < 2) throw std::invalid_argument("--frames " + std::to_string(frames) + " < 2");
  if (pace_ms < 0 || pace_ms > 1000) throw std::invalid_argument("--pace-ms " + std::to_string(pace_ms) + " outside 0..1000");
  if (drop_every < 0 || drop_every == 1) {
    throw std::invalid_argument("--drop-every " + std::to_string(drop_every) + ": 0 (none) or at least 2");
  }
}

std::string RunTrackingBench(const TrackingBenchOptions& options) {
  options.Validate();
  // One core, as the figures are stated: OpenCV's own worker threads would do part of the
  // work outside the thread whose CPU time is measured.
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const vision::CameraModel camera = BenchCamera();
  const vision::ChessboardTarget board;
  const vision::Scene scene = BenchScene(options.seed, board);
  vision::RenderOptions render;
  render.supersampling = 2;
  const vision::Renderer renderer(camera, render);
  std::vector<vision::GrayImage> frames;
  std::vector<Eigen::Isometry3d> poses;
  for (int k = 0; k < options.frames; ++k) {
    poses.push_back(BenchCameraPose(board, k));
    frames.push_back(renderer.Render(scene, poses.back(), options.seed * 1000 + static_cast<uint64_t>(k)));
  }
  // The frames as a camera sending MJPEG gives them (at the quality handeye synth writes), for
  // the decoding's cost beside the tracking's.
  std::vector<vision::EncodedImage> jpegs;
  for (int k = 0; k < options.frames; ++k) {
    jpegs.push_back(vision::Encode(frames[static_cast<size_t>(k)], vision::PixelFormat::kMjpeg, k * kFramePeriodUs,
                                   io::CameraStreamConfig{}.jpeg_quality));
  }
  auto wrap = [](const vision::GrayImage& g) {
    return cv::Mat(g.height, g.width, CV_8UC1, const_cast<uint8_t*>(g.pixels.data()));
  };
  vision::PointTrackerOptions ours;
  ours.camera = camera;  // the parallax check, as the daemon runs it

  // Frame by frame, both on the same frame one after the other, so that both see the same
  // phase of the machine. OpenCV's pyramidal Lucas-Kanade at its defaults (21 x 21, 3 levels,
  // 30 iterations), forward only, with the same detection policy as ours (good features when
  // fewer than min_tracks remain, away from the tracks); ours, vision::PointTracker (ViSP's
  // KLT, the forward-backward and patch checks, detection).
  std::vector<double> cv_track_ms;
  Accuracy cv_accuracy;
  std::vector<cv::Point2f> points, next;
  std::vector<uchar> status;
  std::vector<float> error;
  std::vector<double> decode_ms, jpeg_kb;
  std::vector<double> ours_ms, ours_detect_ms;
  Accuracy ours_accuracy;
  int64_t dropped_checks = 0, dropped_parallax = 0, carried = 0;
  vision::PointTracker tracker(ours);
  std::map<int64_t, Eigen::Vector2d> before;
  // Drift: the same tracker again, with every kKeyframeEvery-th frame a keyframe (Anchor);
  // at those frames, for both, each track's distance from where the point it was found on
  // (its first pixel's ray cast into the scene) projects now, by the track's age.
  vision::PointTracker anchored(ours);
  Drift plain_drift, anchored_drift;
  std::vector<double> anchor_ms;
  auto idle = [&options] {
    if (options.pace_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(options.pace_ms));
  };
  int last = -1;  // the last frame tracked
  int64_t dropped_frames = 0;
  int tracked_frames = 0;  // a keyframe every kKeyframeEvery of them, whichever are dropped
  for (int k = 0; k < options.frames; ++k) {
    if (k > 0 && options.drop_every > 0 && k % options.drop_every == 0) {  // the camera dropped it
      ++dropped_frames;
      continue;
    }
    const cv::Mat frame = wrap(frames[static_cast<size_t>(k)]);
    if (last >= 0 && !points.empty()) {
      idle();
      const double start = vision::ThreadCpuMs();
      cv::calcOpticalFlowPyrLK(wrap(frames[static_cast<size_t>(last)]), frame, points, next, status, error);
      cv_track_ms.push_back(vision::ThreadCpuMs() - start);
      std::vector<cv::Point2f> kept;
      for (size_t i = 0; i < points.size(); ++i) {
        if (!status[i]) continue;
        const std::optional<Eigen::Vector2d> truth =
            TrueEndpoint(scene, camera, poses[static_cast<size_t>(last)], poses[static_cast<size_t>(k)],
                         Eigen::Vector2d(points[i].x, points[i].y));
        if (truth) cv_accuracy.Add((*truth - Eigen::Vector2d(next[i].x, next[i].y)).norm());
        if (next[i].x >= 0 && next[i].y >= 0 && next[i].x < static_cast<float>(frame.cols) &&
            next[i].y < static_cast<float>(frame.rows)) {
          kept.push_back(next[i]);
        }
      }
      points.swap(kept);
    }
    if (static_cast<int>(points.size()) < ours.min_tracks) {
      cv::Mat mask(frame.size(), CV_8UC1, cv::Scalar(255));
      for (const cv::Point2f& p : points) cv::circle(mask, p, static_cast<int>(ours.min_distance_px), cv::Scalar(0), cv::FILLED);
      std::vector<cv::Point2f> fresh;
      cv::goodFeaturesToTrack(frame, fresh, ours.max_tracks - static_cast<int>(points.size()), ours.quality,
                              ours.min_distance_px, mask);
      points.insert(points.end(), fresh.begin(), fresh.end());
    }

    idle();
    const double decode_start = vision::ThreadCpuMs();
    const vision::GrayImage decoded = vision::Decode(jpegs[static_cast<size_t>(k)]);
    decode_ms.push_back(vision::ThreadCpuMs() - decode_start);
    jpeg_kb.push_back(1e-3 * static_cast<double>(jpegs[static_cast<size_t>(k)].data.size()));
    if (decoded.pixels.size() != frames[static_cast<size_t>(k)].pixels.size()) {
      throw std::runtime_error("tracking bench: frame " + std::to_string(k) + " decoded to another size");
    }
    idle();
    const double start = vision::ThreadCpuMs();
    const std::vector<vision::Track>& tracks = tracker.Process(frames[static_cast<size_t>(k)], k * kFramePeriodUs);
    const double ms = vision::ThreadCpuMs() - start;
    if (k > 0) (tracker.last_frame().detected > 0 ? ours_detect_ms : ours_ms).push_back(ms);
    dropped_checks += tracker.last_frame().forward_backward;
    dropped_parallax += tracker.last_frame().parallax;
    anchored.Process(frames[static_cast<size_t>(k)], k * kFramePeriodUs);
    if (tracked_frames++ % kKeyframeEvery == 0) {
      const double anchor_start = vision::ThreadCpuMs();
      const std::vector<vision::Track>& kept = anchored.Anchor();
      if (k > 0) anchor_ms.push_back(vision::ThreadCpuMs() - anchor_start);
      anchored_drift.Add(scene, camera, poses, k, kept);
      plain_drift.Add(scene, camera, poses, k, tracks);
    }
    std::map<int64_t, Eigen::Vector2d> now;
    for (const vision::Track& t : tracks) {
      now[t.id] = t.pixel;
      const auto it = before.find(t.id);
      if (it == before.end()) continue;
      ++carried;
      const std::optional<Eigen::Vector2d> truth =
          TrueEndpoint(scene, camera, poses[static_cast<size_t>(last)], poses[static_cast<size_t>(k)], it->second);
      if (truth) ours_accuracy.Add((*truth - t.pixel).norm());
    }
    last = k;
    before.swap(now);
  }
  cv::setNumThreads(threads);
  // The machine's speed: OpenCV's defaults again on the same frames, back to back, as the
  // reference figures were measured, whatever the pace of the run above.
  const double yardstick_ms = vision::OpenCvTrackingMs(frames, ours);
  std::vector<double> ours_all = ours_ms;
  ours_all.insert(ours_all.end(), ours_detect_ms.begin(), ours_detect_ms.end());

  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(2);
  os << "# handeye-bench --tracking\n\n"
     << options.frames << " rendered frames, " << camera.width << "x" << camera.height
     << " with lens distortion, the camera swinging up to about 1 degree a frame (seed " << options.seed
     << "); " << ours.max_tracks << " tracks at most, new features below " << ours.min_tracks
     << "; one thread (OpenCV's own threads off), CPU time of the thread"
     << (options.pace_ms > 0 ? ", each timed call after " + std::to_string(options.pace_ms) + " ms asleep" : std::string())
     << (options.drop_every > 0 ? "; one frame in " + std::to_string(options.drop_every) + " dropped (" +
                                      std::to_string(dropped_frames) + " frames, a gap in the stamps)"
                                : std::string())
     << ".\n\n"
     << "| per frame | frames | median ms | p99 ms | max ms |\n|---|---|---|---|---|\n"
     << Row("OpenCV calcOpticalFlowPyrLK at its defaults (21x21, 3 levels, 30 iterations), forward only", cv_track_ms)
     << Row("ours (ViSP vpKltOpencv on one pyramid a frame, " + std::to_string(ours.pyramid_levels) + " levels at " +
                std::to_string(ours.coarse_window_px) + "x" + std::to_string(ours.coarse_window_px) + ", the full image at " +
                std::to_string(ours.window_px) + "x" + std::to_string(ours.window_px) +
                "; forward-backward, patch and parallax checks), frames without detection",
            ours_ms)
     << Row("ours, frames with new features detected", ours_detect_ms) << Row("ours, every frame", ours_all)
     << Row("decoding the frame from MJPEG (libjpeg, quality " + std::to_string(io::CameraStreamConfig{}.jpeg_quality) +
                ", " + std::to_string(std::lround(Quantile(jpeg_kb, 0.5))) +
                " kB median): what a camera's MJPEG costs before the tracking",
            decode_ms);
  const double ratio = Quantile(ours_ms, 0.5) / Quantile(cv_track_ms, 0.5);
  const double to_reference = vision::kReferenceOpenCvTrackingMs / yardstick_ms;
  os << "\nours / OpenCV's defaults, median of the frames without detection: " << ratio << "x (target <= 0.65x)\n"
     << "yardstick: OpenCV's defaults on the same frames back to back, after the run: " << yardstick_ms
     << " ms median; the reference figures' machine took " << vision::kReferenceOpenCvTrackingMs
     << " ms. At its speed (times " << vision::kReferenceOpenCvTrackingMs << " / " << yardstick_ms
     << "), ours without detection: median " << to_reference * Quantile(ours_ms, 0.5) << " ms (target about 2), p99 "
     << to_reference * Quantile(ours_ms, 0.99) << " ms (<= 3)\n\n"
     << "| endpoint error of carried tracks vs the truth | tracks | median px | p99 px | off by > 1 px |\n|---|---|---|---|---|\n"
     << AccuracyRow("OpenCV defaults, forward only", cv_accuracy) << AccuracyRow("ours, kept tracks", ours_accuracy)
     << "\nours: " << carried << " tracks carried from frame to frame, " << dropped_checks
     << " dropped by the forward-backward or patch check, " << dropped_parallax
     << " by the parallax check (target: < 0.01 % of kept tracks off by > 1 px)\n\n"
     << "Drift, a keyframe every " << kKeyframeEvery << " frames: each track's distance from where the point it was "
     << "first seen on projects (tracks, median / p90 px, by age in frames):\n\n"
     << "| tracker | 1-19 | 20-49 | 50 and more |\n|---|---|---|---|\n"
     << DriftRow("frame to frame only", plain_drift) << DriftRow("with Anchor at the keyframes", anchored_drift)
     << "\n" << Row("Anchor, per keyframe", anchor_ms);
  return os.str();
}

}  // namespace handeye::app
