#pragma once

#include <cstdint>
#include <memory>
#include <optional>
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
  /// Converged needs at least this many stations used, else partial with a note saying so
  /// (0: no minimum). The targetless mode's: its reconstruction's covariance is tested only
  /// through the residuals (core's misfit test), which with a young reconstruction can miss
  /// an error several sigma large.
  int min_converged_stations = 0;
  /// The candidate motions of the next-motion advice (core::AdviseNextMotion).
  core::MotionAdviceOptions advice;
  /// Throws std::invalid_argument naming the field (and CalibrationOptions::Validate(),
  /// MotionAdviceOptions::Validate()).
  void Validate() const;
};

/// The estimate after the latest station.
struct EstimatorUpdate {
  /// The refinement's calibration, or between refinements the linear one (calibration.refined
  /// false) of the stations the last refinement used plus the newer ones that agree with it.
  core::Calibration calibration;
  io::EstimateStatus status = io::EstimateStatus::kInitialising;
  /// Why the status is degraded, or why the stations were restarted; empty otherwise.
  std::string note;
  bool restarted = false;  ///< the stations before the disagreeing ones were forgotten
  int64_t utime = 0;       ///< stamp of the newest station in the estimate
  int stations = 0;        ///< stations the calibration was made over (its indices refer to them)
  /// The motion from the newest used station that would shrink the worst predicted sigma
  /// (relative to its bound) most; not useful while the rotation is not determined. Kept from
  /// the last refinement between refinements.
  core::MotionAdvice advice;
};

/// What a refinement needs, copied so that it can run on another thread while stations keep
/// arriving. Stations are numbered in the order they were added (serials).
struct RefinementJob {
  std::vector<core::Station> stations;
  /// The joint covariances of the stations' camera poses (the targetless mode's, by utime;
  /// core::CalibrateStations' `correlated`), shared: at 200 stations they are 12 MB. May be
  /// null.
  std::shared_ptr<const std::vector<core::CameraPoseCovariance>> correlated;
  int64_t first_serial = 0;  ///< serial of stations.front()
  uint64_t generation = 0;   ///< Reset, Restore and restarts start a new one
};

/// What a refinement produced (StationEstimator::Refine).
struct RefinementOutcome {
  core::Calibration calibration;
  core::MotionAdvice advice;
};

/// Accumulates stations and judges the daemon's status from core::CalibrateStations
/// (screening, the linear solution, maximum likelihood with estimated noise, the status
/// test): initialising (nothing determined), partial (what Table 1 allows from the motions so
/// far), converged (core says full), degraded (it had converged, and either the newest
/// degraded_after stations are all rejected, the world having changed, or the stations no
/// longer support a full result).
///
/// Two speeds. AddQuick gives at once the linear solution (core::CalibrateLinear) over the
/// stations the last refinement used plus the newer ones that agree with it
/// (core::AgreesWithCalibration); its status never exceeds the last refinement's (partial
/// before the first). The refinement runs on a copy (Job, then the pure Refine, on any
/// thread) and its outcome is taken in with Accept, which judges the status. Add does both
/// in turn. Deterministic: the same stations and the same Accept calls give the same
/// updates. No threads, no clocks.
class StationEstimator {
 public:
  /// Precondition (aborts): policy valid.
  StationEstimator(core::Setup setup, const EstimatorPolicy& policy);

  /// Adds a station and refines at once (AddQuick, then Job, Refine and Accept until nothing
  /// is pending). Returns the refined update (also latest()).
  const EstimatorUpdate& Add(const core::Station& station);
  /// Adds a station; the update is the linear one (see the class comment).
  const EstimatorUpdate& AddQuick(const core::Station& station);
  /// Whether stations arrived (or were restarted) since the last accepted refinement.
  bool RefinementPending() const;
  /// A copy of the stations for the refinement.
  RefinementJob Job() const;
  /// The refinement and the next-motion advice of a job. Pure: safe on any thread.
  static RefinementOutcome Refine(const RefinementJob& job, core::Setup setup,
                                  const EstimatorPolicy& policy);
  /// Takes in a refinement of Job(); one of an older generation (after Reset, Restore or a
  /// restart) is ignored. Returns the update (also latest()).
  const EstimatorUpdate& Accept(const RefinementJob& job, RefinementOutcome outcome);
  /// Replaces the stations by a revised set without refining (the targetless mode: each
  /// keyframe moves the reconstruction's earlier camera poses, so its stations come as a
  /// whole): they get new serials, the next refinement judges them afresh, and one still
  /// running on the previous set is taken in when it ends. The status history is kept; with
  /// more than max_stations the oldest are dropped. `correlated`: the joint covariances of
  /// their camera poses, kept with them for the refinements (Job).
  void Revise(std::vector<core::Station> stations,
              std::shared_ptr<const std::vector<core::CameraPoseCovariance>> correlated = nullptr);
  /// Replaces the stations (a reloaded state) and refines at once.
  const EstimatorUpdate& Restore(std::vector<core::Station> stations);
  /// Forgets every station.
  void Reset();

  const std::vector<core::Station>& stations() const { return stations_; }
  /// The newest update, linear or refined.
  const EstimatorUpdate& latest() const { return latest_; }
  /// The newest update Accept made: what the status, the state and calibration.json report.
  const EstimatorUpdate& refined() const { return refined_; }
  core::Setup setup() const { return setup_; }
  const EstimatorPolicy& policy() const { return policy_; }
  /// Of the stations now held (RefinementJob::generation).
  uint64_t generation() const { return generation_; }
  bool ever_converged() const { return ever_converged_; }

 private:
  // The last refinement taken in, in the serials of the stations it was made over.
  struct Accepted {
    uint64_t generation = 0;
    int64_t first_serial = 0;
    int64_t count = 0;
    core::Calibration calibration;
    io::EstimateStatus status = io::EstimateStatus::kInitialising;
    std::string note;
    core::MotionAdvice advice;
  };
  void RefineNow();
  void DropBefore(int64_t serial);

  core::Setup setup_;
  EstimatorPolicy policy_;
  std::vector<core::Station> stations_;
  std::shared_ptr<const std::vector<core::CameraPoseCovariance>> correlated_;  // of stations_ (Revise)
  int64_t first_serial_ = 0;  // serial of stations_.front()
  uint64_t generation_ = 1;
  std::optional<Accepted> accepted_;
  EstimatorUpdate latest_;
  EstimatorUpdate refined_;
  bool ever_converged_ = false;
};

}  // namespace handeye::pipeline
