#include "handeye/pipeline/station_estimator.h"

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
}

StationEstimator::StationEstimator(core::Setup setup, const EstimatorPolicy& policy)
    : setup_(setup), policy_(policy) {
  policy_.Validate();
}

const EstimatorUpdate& StationEstimator::Add(const core::Station& station) {
  stations_.push_back(station);
  if (static_cast<int>(stations_.size()) > policy_.max_stations) stations_.erase(stations_.begin());
  Recalibrate();
  return latest_;
}

const EstimatorUpdate& StationEstimator::Restore(std::vector<core::Station> stations) {
  stations_ = std::move(stations);
  while (static_cast<int>(stations_.size()) > policy_.max_stations) stations_.erase(stations_.begin());
  ever_converged_ = false;
  Recalibrate();
  return latest_;
}

void StationEstimator::Reset() {
  stations_.clear();
  ever_converged_ = false;
  latest_ = EstimatorUpdate{};
}

// The number of newest stations, in a row, that the calibration left out.
int StationEstimator::NewestRejectedRun() const {
  const std::vector<core::RejectedStation>& rejected = latest_.calibration.rejected;
  int run = 0;
  for (auto it = rejected.rbegin(); it != rejected.rend(); ++it) {
    if (it->index != static_cast<int>(stations_.size()) - 1 - run) break;
    ++run;
  }
  return run;
}

void StationEstimator::Recalibrate() {
  latest_ = EstimatorUpdate{};
  latest_.utime = stations_.empty() ? 0 : stations_.back().utime;
  latest_.calibration = core::CalibrateStations(stations_, setup_, policy_.calibration);
  const core::HandEyeSolution& sol = latest_.calibration.solution;
  switch (sol.status) {
    case core::HandEyeSolution::Status::kInsufficient:
      latest_.status = io::EstimateStatus::kInitialising;
      break;
    case core::HandEyeSolution::Status::kPartial:
      latest_.status = io::EstimateStatus::kPartial;
      break;
    case core::HandEyeSolution::Status::kFull:
      latest_.status = io::EstimateStatus::kConverged;
      break;
  }
  if (ever_converged_ && latest_.status != io::EstimateStatus::kConverged) {
    // Determined once, no longer: not a fresh start but an estimate that lost its support.
    latest_.status = io::EstimateStatus::kDegraded;
    latest_.note = "no longer converged: " + sol.message;
  }
  const int run = NewestRejectedRun();
  if (ever_converged_ && run >= policy_.degraded_after) {
    latest_.status = io::EstimateStatus::kDegraded;
    latest_.note = "the newest " + std::to_string(run) +
                   " stations disagree with the estimate (camera or target moved?)";
    if (policy_.auto_restart) {
      std::vector<core::Station> fresh(stations_.end() - run, stations_.end());
      const std::string note = latest_.note + "; restarted from them";
      stations_ = std::move(fresh);
      ever_converged_ = false;
      Recalibrate();
      latest_.note = note;
      latest_.restarted = true;
      return;
    }
  }
  if (latest_.status == io::EstimateStatus::kConverged) ever_converged_ = true;
  Advise();
}

// The advice needs a rotation to predict camera poses from; the noise is the estimated one
// when the calibration was refined, the prior otherwise.
void StationEstimator::Advise() {
  const core::Calibration& cal = latest_.calibration;
  if (!cal.solution.observability.rotation || cal.used.empty()) return;
  const core::PoseNoise& noise = cal.refined ? cal.noise : policy_.calibration.refinement.noise;
  latest_.advice = core::AdviseNextMotion(stations_, cal.used, setup_, cal.solution.X, noise,
                                          policy_.calibration.bounds, policy_.advice);
}

}  // namespace handeye::pipeline
