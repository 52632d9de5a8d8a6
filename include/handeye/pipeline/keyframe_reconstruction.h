#pragma once

#include <cstdint>
#include <deque>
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
/// world and unit (station.segment: the reconstruction's segment, each with its own unknown
/// scale and reference frame in the solvers). A segment is used once it has
/// core::kMinSegmentStations posed keyframes among the newest max_stations stations (fewer
/// cannot fit its scale and frame), and at most the newest core::kMaxSegments of those; the
/// others are counted and named in the notes. No threads, no clocks.
class KeyframeReconstruction {
 public:
  /// Throws std::invalid_argument for invalid options or camera, or max_stations < 3. The
  /// reconstruction keeps what options.max_keyframes says (0: everything).
  KeyframeReconstruction(const vision::CameraModel& camera, const vision::ReconstructionOptions& options,
                         int max_stations);

  /// Adds the next keyframe (time order) to the reconstruction.
  void Add(const Keyframe& keyframe);
  /// Bundle-adjusts the open segment whole (the end of a log).
  void Finish();
  /// The open segment's joint covariance at its poses now
  /// (vision::IncrementalReconstruction::UpdateCovariance; cubic in its keyframes).
  void UpdateCovariance();

  /// The stations of the segments used (see the class comment), oldest first, at most
  /// max_stations newest.
  std::vector<core::Station> Stations() const;
  /// The joint covariances of the keyframe poses (vision::PoseCovariance) as the solvers take
  /// them, by the stations' utimes: one per segment that has one (its end, Finish or
  /// UpdateCovariance).
  std::vector<core::CameraPoseCovariance> Covariances() const;
  /// The utimes of the keyframes some covariance of Covariances() covers, ascending (without
  /// copying the covariances).
  std::vector<int64_t> CoveredUtimes() const;
  /// The segments the stations come from, ascending.
  std::vector<int> UsedSegments() const;
  /// Posed keyframes of each segment, in segment order.
  std::vector<int> PosedPerSegment() const;
  const vision::Reconstruction& reconstruction() const { return rec_.result(); }
  /// One line per segment not used ("segment 1 (2 keyframes) not used: ...").
  std::vector<std::string> Notes() const;

 private:
  vision::IncrementalReconstruction rec_;
  int max_stations_;
  // Of the kept keyframes (reconstruction().keyframes), in the same order.
  std::deque<int64_t> utimes_;
  std::deque<Eigen::Isometry3d> hand_;
};

}  // namespace handeye::pipeline
