#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "handeye/core/calibration.h"
#include "handeye/core/motion.h"
#include "handeye/core/next_motion.h"
#include "handeye/io/lcm_outputs.h"

namespace handeye::pipeline {

/// How the stations become an estimate and a published status.
struct EstimatorPolicy {
  /// Screening, noise model and status bounds (core::CalibrateStations).
  core::CalibrationOptions calibration;
  /// This many newest stations in a row rejected by the screening, after the estimate had
  /// converged, make the status degraded (a bumped camera, a moved target).
  int degraded_after = 3;
  /// When degraded: forget the stations before the disagreeing ones and start again from
  /// them, instead of waiting for a reset command.
  bool auto_restart = false;
  /// Stations kept; beyond this the oldest is forgotten (a daemon that runs for weeks).
  int max_stations = 200;
  /// The candidate motions of the next-motion advice (core::AdviseNextMotion).
  core::MotionAdviceOptions advice;
  /// Throws std::invalid_argument naming the field (and CalibrationOptions::Validate(),
  /// MotionAdviceOptions::Validate()).
  void Validate() const;
};

/// The estimate after the latest station.
struct EstimatorUpdate {
  core::Calibration calibration;
  io::EstimateStatus status = io::EstimateStatus::kInitialising;
  /// Why the status is degraded, or why the stations were restarted; empty otherwise.
  std::string note;
  bool restarted = false;  ///< the stations before the disagreeing ones were forgotten
  int64_t utime = 0;       ///< stamp of the newest station
  /// The motion from the newest used station that would shrink the worst predicted sigma
  /// (relative to its bound) most; not useful while the rotation is not determined.
  core::MotionAdvice advice;
};

/// Accumulates stations and recalibrates on each (core::CalibrateStations: screening, the
/// linear solution, maximum likelihood with estimated noise, the status test) and judges the
/// daemon's status: initialising (nothing determined), partial (what Table 1 allows from the
/// motions so far), converged (core says full), degraded (it had converged, and either the
/// newest degraded_after stations are all rejected, the world having changed, or the stations
/// no longer support a full result). Deterministic: the same
/// stations give the same updates. No threads, no clocks.
class StationEstimator {
 public:
  /// Precondition (aborts): policy valid.
  StationEstimator(core::Setup setup, const EstimatorPolicy& policy);

  /// Adds a station and recalibrates. Returns the new update (also latest()).
  const EstimatorUpdate& Add(const core::Station& station);
  /// Replaces the stations (a reloaded state) and recalibrates.
  const EstimatorUpdate& Restore(std::vector<core::Station> stations);
  /// Forgets every station.
  void Reset();

  const std::vector<core::Station>& stations() const { return stations_; }
  const EstimatorUpdate& latest() const { return latest_; }
  core::Setup setup() const { return setup_; }
  bool ever_converged() const { return ever_converged_; }

 private:
  void Recalibrate();
  int NewestRejectedRun() const;
  void Advise();

  core::Setup setup_;
  EstimatorPolicy policy_;
  std::vector<core::Station> stations_;
  EstimatorUpdate latest_;
  bool ever_converged_ = false;
};

}  // namespace handeye::pipeline
