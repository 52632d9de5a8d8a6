#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "handeye/core/motion.h"
#include "handeye/robot/pose_interpolation.h"

namespace handeye::robot {

/// How EstimateTimeOffset searches, samples and judges. Times in seconds unless named _us.
struct TimeOffsetOptions {
  /// Offsets searched: [center_s - half_range_s, center_s + half_range_s].
  double center_s = 0.0;
  double half_range_s = 0.5;
  /// Step of the coarse grid. 0: the median camera sample period, made finer when the range
  /// would then hold fewer than 20 steps.
  double grid_step_s = 0.0;
  /// The golden-section refinement stops when its bracket is narrower than this.
  double tolerance_s = 1e-5;
  /// Step of the central second difference that gives the cost's curvature at the minimum.
  /// Within the quadratic basin for robot-like speeds (a 10 ms offset turns a 1 rad/s arm by
  /// 0.01 rad), and wider than the kinks the 50 Hz interpolation leaves in the cost.
  double curvature_step_s = 0.01;
  /// The refinement and the curvature average the cost over this many offsets spread evenly
  /// across one robot sample period (1: no averaging). Interpolated robot poses are noisiest
  /// at the samples themselves, which gives the raw cost a cusp wherever shifted camera
  /// stamps meet robot stamps; the average flattens it.
  int smoothing_shifts = 4;
  /// Camera samples used as stations, evenly spread over those whose shifted stamps lie within
  /// the robot stream for every offset searched.
  int max_stations = 300;
  /// Station pairs used, evenly taken from the informative ones (below).
  int max_pairs = 3000;
  /// A pair is informative when its camera rotation is at least this, rad: over short pairs
  /// the offset shifts both ends alike and cancels.
  double min_pair_angle_rad = 0.2;
  /// Fewer usable stations or informative pairs than these: no estimate.
  int min_stations = 20;
  int min_pairs = 50;
  /// The cost is flat (no estimate) when its largest value on the grid is less than
  /// (1 + min_cost_rise) times its smallest: the motion does not tell offsets apart.
  double min_cost_rise = 1.0;
  /// AssociationOptions::max_dt_us of the association at each candidate offset, microseconds.
  int64_t max_dt_us = 20'000;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// The camera-to-robot clock offset: camera stamp + seconds = robot stamp.
struct TimeOffsetEstimate {
  enum class Status {
    kOk,
    kTooFewSamples,  ///< too few camera samples overlap the robot stream over the whole range
    kNoRotation,     ///< too few pairs rotate by min_pair_angle_rad (stationary or translating)
    kFlatCost,       ///< the cost barely changes with the offset (too little motion)
    kAtRangeEdge,    ///< the minimum lies at the edge of the range: widen or move it
  };
  Status status = Status::kTooFewSamples;
  std::string message;
  double seconds = 0.0;      ///< the offset; the best found when status is kAtRangeEdge
  double std_seconds = 0.0;  ///< 1 sigma; 0 unless kOk
  /// Mean squared rotation residual of the best hand-eye rotation over the pairs at `seconds`,
  /// rad^2 (1.5 times the smallest eigenvalue of the rotation block over the pair weight).
  double cost = 0.0;
  int stations = 0;  ///< camera samples used as stations
  int pairs = 0;     ///< station pairs in the cost
  bool usable() const { return status == Status::kOk; }
  /// The offset in microseconds, for AssociationOptions::time_offset_us.
  int64_t offset_us() const;
};

/// Estimates the offset dt that puts camera stamps on the robot clock (camera utime + dt =
/// robot utime) from continuous streams, by the consistency of the hand-eye rotation: at each
/// candidate dt the stations are associated by AssociateByTime (robot poses interpolated at
/// the shifted stamps), their pairs accumulated into the rotation block of A X = X B
/// (core::RotationRows), and the cost is the mean squared rotation residual of the best
/// rotation, 1.5 e0 / W (as SolveHandEye's inconsistent-motions test reads it). A wrong dt
/// makes the interpolated hand motion disagree with the camera motion wherever the arm turns,
/// whatever the setup, the scale mode or the length unit.
///
/// Stations: at most max_stations camera samples spread over the recording. Pairs: those
/// whose camera rotation reaches min_pair_angle_rad (chosen once, from the camera poses, so
/// the cost compares like with like at every dt), at most max_pairs evenly taken from all of
/// them. Search: a grid over the range, then golden section around the grid minimum.
/// Deterministic. Preconditions: robot samples sorted by utime (checked; a violation aborts,
/// as in AssociateByTime), finite poses, options.Validate() called. Never throws; failure is
/// a status with a message.
TimeOffsetEstimate EstimateTimeOffset(const std::vector<RobotSample>& robot,
                                      const std::vector<CameraSample>& camera, core::Setup setup,
                                      const TimeOffsetOptions& options);

const char* ToString(TimeOffsetEstimate::Status status);

}  // namespace handeye::robot
