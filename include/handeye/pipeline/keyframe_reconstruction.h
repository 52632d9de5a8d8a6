#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/motion.h"
#include "handeye/pipeline/station_taker.h"
#include "handeye/vision/camera_model.h"
#include "handeye/vision/reconstruction.h"

namespace handeye::pipeline {

/// The targetless mode's stations: keyframes (StationTaker's, or the offline selection's)
/// reconstructed up to scale one at a time (vision::IncrementalReconstruction), each posed
/// keyframe with its flange pose a station whose camera pose is T_cam_world in its segment's
/// unit. The refinement holds one reference frame (core::RefineHandEye's Z), and each segment
/// has its own world, so the stations are those of one segment: the one with the most posed
/// keyframes (the earliest of equals); the others are counted and named in the notes. No
/// threads, no clocks.
class KeyframeReconstruction {
 public:
  /// Throws std::invalid_argument for invalid options or camera, or max_stations < 3.
  KeyframeReconstruction(const vision::CameraModel& camera, const vision::ReconstructionOptions& options,
                         int max_stations);

  /// Adds the next keyframe (time order) to the reconstruction.
  void Add(const Keyframe& keyframe);
  /// Bundle-adjusts the open segment whole (the end of a log).
  void Finish();

  /// The stations of the segment used (see the class comment), oldest first, at most
  /// max_stations newest; station.segment 0 (one unknown scale).
  std::vector<core::Station> Stations() const;
  /// The segment the stations come from; -1 before any.
  int UsedSegment() const;
  /// Posed keyframes of each segment, in segment order.
  std::vector<int> PosedPerSegment() const;
  const vision::Reconstruction& reconstruction() const { return rec_.result(); }
  /// One line per segment not used ("segment 1 (5 keyframes) not used: ...").
  std::vector<std::string> Notes() const;
  int64_t keyframe_utime(int k) const { return utimes_[static_cast<size_t>(k)]; }

 private:
  vision::IncrementalReconstruction rec_;
  int max_stations_;
  std::vector<int64_t> utimes_;
  std::vector<Eigen::Isometry3d> hand_;
};

}  // namespace handeye::pipeline
