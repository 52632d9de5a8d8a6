#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/image.h"

namespace handeye::vision {

/// Options of PointTracker; Validate() is called by its constructor.
struct PointTrackerOptions {
  int max_tracks = 300;           ///< tracks kept at most
  int min_tracks = 200;           ///< below this, new features are detected in the empty regions
  int window_px = 11;             ///< side of the Lucas-Kanade window (OpenCV's winSize), pixels
  /// ... on the pyramid's levels above the full image, which only bring each point within
  /// reach of the full image's window_px pass (at most window_px: the pyramids are padded
  /// for window_px).
  int coarse_window_px = 9;
  int pyramid_levels = 3;         ///< levels above the full image
  double quality = 0.01;          ///< good-features quality, relative to the best corner
  double min_distance_px = 12.0;  ///< between features, and from a new feature to any track
  /// A new feature's corner strength must reach this: the smaller eigenvalue of its 15x15
  /// patch's structure tensor, the mean of (gradient gradient^T) per pixel, (grey levels /
  /// pixel)^2. Image noise of standard deviation s gives about s^2 / 2 (central differences);
  /// texture gives hundreds. quality is relative to the strongest corner outside the tracks
  /// (cv::goodFeaturesToTrack's mask), so without this floor a scene with one textured object
  /// (a chessboard on a plain wall) or none gets features on the plain regions' noise, which
  /// wander.
  double min_corner_strength = 3.0;
  /// A track is dropped when tracking it back from the new frame lands farther than this from
  /// where it was (the forward-backward check), pixels.
  double max_forward_backward_px = 0.5;
  /// ... or when the 15x15 patch it arrived at differs from the one it left by more than this
  /// mean absolute grey difference (an occlusion, a patch that happened to track both ways).
  double max_patch_error = 12.0;
  int border_px = 8;              ///< tracks this close to the image border are dropped
  /// Anchor: a track whose position re-tracked from the last keyframe differs from the
  /// frame-to-frame chain's by more than this is dropped, pixels.
  double max_anchor_shift_px = 3.0;
  /// The camera, for the parallax check (which needs undistorted points); without it the
  /// check is off.
  std::optional<CameraModel> camera;
  /// The parallax check: the tracks carried into a frame (their positions in both frames
  /// undistorted) are fitted with the homography of a plane (RANSAC) and the epipole; each
  /// track of a rigid scene lies where the homography puts it plus a parallax along the line
  /// from the epipole, and one whose step leaves that line by more than this is dropped (a
  /// point sliding along an occluding edge, a window on two surfaces), pixels (converted with
  /// fx). The threshold rises to 5 robust standard deviations of the frame's distances when the
  /// tracks are that noisy; a frame where fewer than 80 % of the tracks off the plane agree on
  /// the epipole is not judged. It is exact with a plane that most tracks lie near (a table,
  /// a wall); in a scene of scattered depths the fitted homography is no plane's and a few
  /// good tracks may be dropped with the bad (0.4 % of the steps in the unit test). 0: off.
  double max_parallax_px = 0.3;
  /// Throws std::invalid_argument naming the field.
  void Validate() const;
};

/// One tracked point in the current frame.
struct Track {
  int64_t id = 0;  ///< the same from frame to frame while the point is tracked; never reused
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  ///< distorted image coordinates
};

/// What one frame did to the tracks.
struct TrackerFrameStats {
  int tracked = 0;             ///< tracks carried over from the previous frame
  int lost = 0;                ///< not found by KLT
  /// Tracked again through the whole pyramid from where they were, because the
  /// constant-velocity prediction led nowhere (not found from there) or astray (rejected by
  /// the checks below): a dropped frame, a jerk. Counted whether found then or not.
  int retracked = 0;
  /// Found on the short path from where their velocity put them (the constant-velocity
  /// prediction held), whatever the checks said of them then.
  int predicted = 0;
  int forward_backward = 0;    ///< dropped by the forward-backward or the patch check
  int parallax = 0;            ///< dropped by the parallax check
  int border = 0;              ///< dropped at the border
  int detected = 0;            ///< new tracks
  int anchor_dropped = 0;      ///< dropped by Anchor (the chain and the patch disagree)
  int anchor_retaken = 0;      ///< Anchor could not align the patch: taken afresh
  /// The frame lost or dropped 80 % or more of at least 40 tracks at once (a corrupt frame
  /// that decoded, a flash) and was held: it gives no tracks (Process, tracks() and Anchor()
  /// are empty), and the next frame is tracked from the last one kept. At most two frames in
  /// a row are held; the counts above say what this frame did.
  bool held = false;
};

/// Image-to-image point tracking for the targetless mode: ViSP's pyramidal KLT (vpKltOpencv)
/// from frame to frame (a track is started where its last velocity puts it, and goes through
/// the pyramid's first level only; one found more than 2 px from there, or not found, or
/// rejected by the checks, is tracked again through the whole pyramid from where it was, as
/// is a track found in the last frame, and every track of a frame where a quarter of the
/// predicted ones are), a forward-backward check (each point tracked back into the previous
/// frame with OpenCV's pyramidal Lucas-Kanade must land within max_forward_backward_px of
/// where it started, and its patch match within max_patch_error), with a camera the parallax
/// check (max_parallax_px: each step must fit the rigid scene's plane-and-epipole geometry of
/// the frame), and when fewer than
/// min_tracks survive, good features detected away from the surviving tracks
/// (min_distance_px), their quality relative to the strongest corner there and their
/// strength above min_corner_strength, so that the tracks cover the textured image and their
/// number stays up. Track ids survive across frames. Pixels stay distorted: the
/// reconstruction undistorts through the camera model.
class PointTracker {
 public:
  /// Throws std::invalid_argument for invalid options.
  explicit PointTracker(const PointTrackerOptions& options = {});
  ~PointTracker();
  PointTracker(const PointTracker&) = delete;
  PointTracker& operator=(const PointTracker&) = delete;

  /// Tracks into `image`, stamped `utime` (microseconds, on the clock of every image given;
  /// the first image, or one of another size than the last, starts afresh with detection
  /// only). The prediction's velocities are per second, so a dropped frame (a gap in the
  /// stamps) or a held one is predicted across, for gaps of up to 4 times the shortest frame
  /// interval seen. Returns the tracks in it: none when the frame is held
  /// (TrackerFrameStats::held). Throws std::invalid_argument, the tracker unchanged, for an
  /// image whose size disagrees with its pixels or whose stamp is not after the last image's.
  const std::vector<Track>& Process(const GrayImage& image, int64_t utime);
  /// The image of the last Process is a keyframe: each track's patch, as it was where the
  /// track was found, is aligned with this image by an affine warp (inverse-compositional
  /// Lucas-Kanade, brightness and contrast normalised), starting where the frame-to-frame
  /// chain put the track and from the warp of the last alignment, and the track takes the
  /// position the patch's centre lands on. Frame-to-frame tracking drifts: its
  /// translation-only window follows a patch whose view changes (on the tracking benchmark
  /// 0.4 px median from the truth after 20 to 50 frames, 0.04 px with this every 5 frames).
  /// A track whose aligned position is more than max_anchor_shift_px from the chain's is
  /// dropped (the two disagree: an occlusion, a point sliding along an edge); one whose patch
  /// cannot be aligned (the view changed too much since) goes on from the chain with its
  /// patch taken afresh; near the border, where the warped patch leaves the image, the
  /// chain's position stands. Returns the tracks.
  const std::vector<Track>& Anchor();
  /// Forgets every track (a dark frame, a cut in the stream); the next image starts afresh,
  /// whatever its stamp.
  void Reset();

  const std::vector<Track>& tracks() const;
  const TrackerFrameStats& last_frame() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace handeye::vision
