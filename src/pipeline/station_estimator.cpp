#include "handeye/pipeline/station_estimator.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <utility>

namespace handeye::pipeline {

void EstimatorPolicy::Validate() const {
  calibration.Validate();
  advice.Validate();
  if (degraded_after < 1) throw std::invalid_argument("degraded_after must be >= 1");
  if (max_stations < 3) throw std::invalid_argument("max_stations must be >= 3");
  if (min_converged_stations < 0) throw std::invalid_argument("min_converged_stations must be >= 0");
}

StationEstimator::StationEstimator(core::Setup setup, const EstimatorPolicy& policy)
    : setup_(setup), policy_(policy) {
  policy_.Validate();
  // Room for the cap and the one station over it, so that the vector never reallocates.
  stations_.reserve(static_cast<size_t>(policy_.max_stations) + 1);
}

namespace {

io::EstimateStatus StatusOf(core::HandEyeSolution::Status s) {
  switch (s) {
    case core::HandEyeSolution::Status::kInsufficient: return io::EstimateStatus::kInitialising;
    case core::HandEyeSolution::Status::kPartial: return io::EstimateStatus::kPartial;
    case core::HandEyeSolution::Status::kFull: return io::EstimateStatus::kConverged;
  }
  return io::EstimateStatus::kInitialising;
}

// Initialising < partial < converged; degraded is not on this scale.
int Rank(io::EstimateStatus s) {
  switch (s) {
    case io::EstimateStatus::kInitialising: return 0;
    case io::EstimateStatus::kPartial: return 1;
    case io::EstimateStatus::kConverged: return 2;
    case io::EstimateStatus::kDegraded: return 0;
  }
  return 0;
}

// The number of newest stations, in a row, that the calibration over `count` stations left
// out.
int NewestRejectedRun(const core::Calibration& cal, int64_t count) {
  int run = 0;
  for (auto it = cal.rejected.rbegin(); it != cal.rejected.rend(); ++it) {
    if (it->index != count - 1 - run) break;
    ++run;
  }
  return run;
}

}  // namespace

const EstimatorUpdate& StationEstimator::Add(const core::Station& station) {
  AddQuick(station);
  RefineNow();
  return latest_;
}

const EstimatorUpdate& StationEstimator::AddQuick(const core::Station& station) {
  stations_.push_back(station);
  if (static_cast<int>(stations_.size()) > policy_.max_stations) DropBefore(first_serial_ + 1);
  // The stations the last refinement used, and the newer ones that agree with it (all of
  // them before the first refinement).
  std::vector<core::Station> quick;
  quick.reserve(stations_.size());
  const bool have = accepted_ && accepted_->generation == generation_;
  const int64_t newer_from = have ? accepted_->first_serial + accepted_->count : first_serial_;
  if (have) {
    for (int i : accepted_->calibration.used) {
      const int64_t k = accepted_->first_serial + i - first_serial_;
      if (k >= 0 && k < static_cast<int64_t>(stations_.size())) quick.push_back(stations_[static_cast<size_t>(k)]);
    }
  }
  int disagreeing = 0;
  for (int64_t k = std::max<int64_t>(newer_from - first_serial_, 0);
       k < static_cast<int64_t>(stations_.size()); ++k) {
    const core::Station& s = stations_[static_cast<size_t>(k)];
    if (have && accepted_->calibration.refined &&
        !core::AgreesWithCalibration(s, setup_, accepted_->calibration, policy_.calibration)) {
      ++disagreeing;
      continue;
    }
    quick.push_back(s);
  }
  EstimatorUpdate u;
  u.calibration = core::CalibrateLinear(quick, setup_, policy_.calibration);
  u.stations = static_cast<int>(quick.size());
  u.utime = station.utime;
  // Never more than the last refinement said, nor converged before one has.
  const io::EstimateStatus ceiling = have ? accepted_->status : io::EstimateStatus::kPartial;
  u.status = StatusOf(u.calibration.solution.status);
  if (ceiling == io::EstimateStatus::kDegraded) {
    u.status = io::EstimateStatus::kDegraded;
  } else if (Rank(ceiling) < Rank(u.status)) {
    u.status = ceiling;
  }
  if (have) {
    u.note = accepted_->note;
    u.advice = accepted_->advice;
  }
  if (disagreeing > 0) {
    const std::string left_out = std::to_string(disagreeing) +
                                 " new station(s) disagree with the last refinement and wait for "
                                 "the next";
    u.note = u.note.empty() ? left_out : u.note + "; " + left_out;
  }
  latest_ = std::move(u);
  return latest_;
}

bool StationEstimator::RefinementPending() const {
  if (stations_.empty()) return false;
  if (!accepted_ || accepted_->generation != generation_) return true;
  return accepted_->first_serial + accepted_->count <
         first_serial_ + static_cast<int64_t>(stations_.size());
}

RefinementJob StationEstimator::Job() const {
  return RefinementJob{stations_, correlated_, first_serial_, generation_};
}

RefinementOutcome StationEstimator::Refine(const RefinementJob& job, core::Setup setup,
                                           const EstimatorPolicy& policy) {
  RefinementOutcome out;
  static const std::vector<core::CameraPoseCovariance> kNone;
  out.calibration = core::CalibrateStations(job.stations, setup, policy.calibration,
                                            job.correlated ? *job.correlated : kNone);
  // The advice needs a rotation to predict camera poses from; the noise is the estimated one
  // when the calibration was refined, the prior otherwise.
  const core::Calibration& cal = out.calibration;
  if (cal.solution.observability.rotation && !cal.used.empty()) {
    const core::PoseNoise& noise = cal.refined ? cal.noise : policy.calibration.refinement.noise;
    out.advice = core::AdviseNextMotion(job.stations, cal.used, setup, cal.solution.X, noise,
                                        policy.calibration.bounds, policy.advice);
  }
  return out;
}

const EstimatorUpdate& StationEstimator::Accept(const RefinementJob& job, RefinementOutcome outcome) {
  if (job.generation != generation_) return latest_;
  EstimatorUpdate u;
  u.utime = job.stations.empty() ? 0 : job.stations.back().utime;
  u.stations = static_cast<int>(job.stations.size());
  u.calibration = std::move(outcome.calibration);
  u.advice = outcome.advice;
  const core::HandEyeSolution& sol = u.calibration.solution;
  u.status = StatusOf(sol.status);
  const int used = static_cast<int>(u.calibration.used.size());
  if (u.status == io::EstimateStatus::kConverged && used < policy_.min_converged_stations) {
    u.status = io::EstimateStatus::kPartial;
    u.note = "everything determined on " + std::to_string(used) + " stations, but converged needs " +
             std::to_string(policy_.min_converged_stations);
  }
  if (ever_converged_ && u.status != io::EstimateStatus::kConverged) {
    // Determined once, no longer: not a fresh start but an estimate that lost its support.
    u.status = io::EstimateStatus::kDegraded;
    u.note = "no longer converged: " + sol.message;
  }
  const int64_t count = static_cast<int64_t>(job.stations.size());
  const int run = NewestRejectedRun(u.calibration, count);
  if (ever_converged_ && run >= policy_.degraded_after) {
    u.status = io::EstimateStatus::kDegraded;
    u.note = "the newest " + std::to_string(run) +
             " stations disagree with the estimate (camera or target moved?)";
    if (policy_.auto_restart) {
      // Start again from the disagreeing stations (and any taken since the job): a new
      // generation, which the next refinement judges afresh.
      DropBefore(job.first_serial + count - run);
      ever_converged_ = false;
      ++generation_;
      accepted_.reset();
      u.note += "; restarted from them";
      u.restarted = true;
      latest_ = refined_ = std::move(u);
      return latest_;
    }
  }
  if (u.status == io::EstimateStatus::kConverged) ever_converged_ = true;
  accepted_ = Accepted{generation_, job.first_serial, count, u.calibration, u.status, u.note, u.advice};
  latest_ = refined_ = std::move(u);
  return latest_;
}

// Refines until nothing is pending: once, or twice after a restart (whose note the final
// update keeps).
void StationEstimator::RefineNow() {
  std::string restart_note;
  while (RefinementPending()) {
    const RefinementJob job = Job();
    const EstimatorUpdate& u = Accept(job, Refine(job, setup_, policy_));
    if (u.restarted) restart_note = u.note;
  }
  if (!restart_note.empty()) {
    latest_.note = refined_.note = restart_note;
    latest_.restarted = refined_.restarted = true;
  }
}

void StationEstimator::DropBefore(int64_t serial) {
  const int64_t drop = std::clamp<int64_t>(serial - first_serial_, 0, static_cast<int64_t>(stations_.size()));
  stations_.erase(stations_.begin(), stations_.begin() + drop);
  first_serial_ += drop;
}

void StationEstimator::Revise(std::vector<core::Station> stations,
                              std::shared_ptr<const std::vector<core::CameraPoseCovariance>> correlated) {
  first_serial_ += static_cast<int64_t>(stations_.size());
  stations_ = std::move(stations);
  correlated_ = std::move(correlated);
  const int64_t excess = static_cast<int64_t>(stations_.size()) - policy_.max_stations;
  if (excess > 0) DropBefore(first_serial_ + excess);
}

const EstimatorUpdate& StationEstimator::Restore(std::vector<core::Station> stations) {
  first_serial_ += static_cast<int64_t>(stations_.size());
  stations_ = std::move(stations);
  correlated_.reset();
  stations_.reserve(static_cast<size_t>(policy_.max_stations) + 1);
  const int64_t excess = static_cast<int64_t>(stations_.size()) - policy_.max_stations;
  if (excess > 0) DropBefore(first_serial_ + excess);
  ever_converged_ = false;
  ++generation_;
  accepted_.reset();
  latest_ = refined_ = EstimatorUpdate{};
  RefineNow();
  return latest_;
}

void StationEstimator::Reset() {
  first_serial_ += static_cast<int64_t>(stations_.size());
  stations_.clear();
  correlated_.reset();
  ever_converged_ = false;
  ++generation_;
  accepted_.reset();
  latest_ = refined_ = EstimatorUpdate{};
}

}  // namespace handeye::pipeline
