#pragma once

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "handeye/core/motion.h"
#include "handeye/io/scenario_file.h"

namespace handeye::app {

/// How stations are taken from a recorded log (offline; the daemon's keyframe policy).
struct LogStationOptions {
  /// Added to every image stamp to express it on the robot clock, microseconds.
  int64_t time_offset_us = 0;
  /// The arm counts as still at t when the joints at t - w, t - w/2, t + w/2 and t + w
  /// (w = still_window_us) all lie within still_tolerance_rad (rad or m) of those at t. The
  /// tolerance must exceed the encoder noise, interpolated between two states.
  int64_t still_window_us = 100'000;
  double still_tolerance_rad = 2e-4;
  /// Largest interval between two joint states the poses are interpolated across.
  int64_t max_gap_us = 20'000;
  /// Targetless (the seed paper's section 4): no target model; points are tracked through
  /// every image, the still periods' middle images are keyframes, and the camera poses come
  /// from the reconstruction up to one scale per segment (Station::segment). Otherwise the
  /// target of config.scene is detected.
  bool targetless = false;
  /// Targetless: where the points come from. kTracked: tracked through every image (above).
  /// kTargetCorners: the target detector's corners in the still periods' middle images, as
  /// the seed's Experiment 1 did ("the same points, extracted from the calibration grid, but
  /// not its 3D model"): each corner's index is its track id, the target's geometry is not
  /// used, and the camera poses still come from the reconstruction up to scale. Needs a
  /// target in config.scene.
  enum class Points { kTracked, kTargetCorners };
  Points points = Points::kTracked;
  /// Throws std::invalid_argument naming the field. Inline: `handeye` checks the options
  /// before it loads the vision module that reads the log.
  void Validate() const {
    if (still_window_us <= 0) throw std::invalid_argument("still_window_us must be positive");
    if (!(still_tolerance_rad > 0.0) || !std::isfinite(still_tolerance_rad)) {
      throw std::invalid_argument("still_tolerance_rad must be a positive number");
    }
    if (max_gap_us <= 0) throw std::invalid_argument("max_gap_us must be positive");
  }
};

/// What the log gave, and what it did not.
struct LogStations {
  std::vector<core::Station> stations;  ///< one per still period with the target found
  /// Targetless: the reconstruction's joint covariances of the stations' camera poses.
  std::vector<core::CameraPoseCovariance> covariances;
  int64_t joint_states = 0;             ///< decoded and accepted
  int64_t joint_states_rejected = 0;    ///< decoded but rejected by the kinematics
  int64_t images = 0;                   ///< decoded and in time order (the images used)
  int64_t undecodable = 0;              ///< messages on the two channels that failed to decode
  /// Decoded but skipped: stamped not after the image before, or more than
  /// daemon.max_stamp_ahead_s ahead of the log's clock.
  int64_t images_out_of_order = 0;
  int64_t images_corrupt = 0;           ///< images whose pixels did not decode (a corrupt JPEG),
                                        ///< of those the calibration looked at; each skipped
  int64_t still_images = 0;
  int64_t unknown_stillness = 0;        ///< images without joint states around them
  int64_t still_periods = 0;
  int64_t target_not_found = 0;         ///< still periods without a usable detection (targetless:
                                        ///< keyframes the reconstruction could not pose)
  /// Targetless: keyframes whose image was corrupt or held by the tracker, taken from the next
  /// usable image instead.
  int64_t keyframes_moved = 0;
  /// Targetless: the reconstruction's segments (each a new unknown scale) and why each began,
  /// and the tracks: per keyframe how many, and of the tracks at one keyframe how many reach
  /// the next (the median over keyframe pairs, percent).
  int segments = 0;
  std::vector<std::string> segment_reasons;
  std::vector<int> keyframe_tracks;
  double median_track_survival_percent = 0.0;
  int64_t log_defects = 0;              ///< garbage or truncated stretches of the log file
  std::vector<std::string> warnings;    ///< first few problems, for the user
};

/// Replays the log, turns joint states into flange poses with the configured robot, finds
/// the periods in which the arm is still, and (targetless: see LogStationOptions) in the
/// middle image of each detects the target
/// of config.scene (its first chessboard, a warning when there are several, or its first
/// AprilTag board; a scene with both is refused) to get T_cam_target. An image whose
/// stillness cannot be judged (joint states missing around it) neither extends nor ends a
/// still period. Channels, intrinsics and robot are taken from config (a scenario file or a
/// daemon configuration with the same sections). Throws io::IoError when the log cannot be
/// read, io::InputError naming config.path when it has no target or targets of both kinds,
/// std::invalid_argument when options.Validate() does; everything else is counted.
LogStations StationsFromLog(const std::string& log_path, const io::Scenario& config,
                            const LogStationOptions& options);

}  // namespace handeye::app
