#include "reconstruction_worker.h"

#include <algorithm>
#include <utility>

namespace handeye::daemon {

ReconstructionWorker::ReconstructionWorker(const vision::CameraModel& camera,
                                           const vision::ReconstructionOptions& options,
                                           int max_stations, Threading threading, double cpu_fraction,
                                           int max_waiting)
    : camera_(camera),
      options_(options),
      max_stations_(max_stations),
      max_waiting_(max_waiting),
      rec_(camera, options, max_stations),
      covariance_budget_(threading == Threading::kThreaded ? cpu_fraction : 1.0) {
  if (threading == Threading::kThreaded) thread_ = std::thread([this] { Run(); });
}

ReconstructionWorker::~ReconstructionWorker() {
  if (!thread_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

void ReconstructionWorker::Submit(pipeline::Keyframe keyframe) {
  if (!thread_.joinable()) {
    Reconstruct(keyframe, false);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (static_cast<int>(waiting_.size()) >= max_waiting_) {
      waiting_.pop_front();
      ++dropped_;
    }
    waiting_.push_back(std::move(keyframe));
  }
  changed_.notify_all();
}

std::optional<ReconstructionSnapshot> ReconstructionWorker::TakeSnapshot() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::optional<ReconstructionSnapshot> out = std::move(snapshot_);
  snapshot_.reset();
  return out;
}

bool ReconstructionWorker::Busy() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return running_ || !waiting_.empty();
}

void ReconstructionWorker::Wait() {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [this] { return !running_ && waiting_.empty(); });
}

void ReconstructionWorker::Settle() {
  std::unique_lock<std::mutex> lock(mutex_);
  settle_ = true;
  changed_.notify_all();
  changed_.wait(lock, [this] { return !running_ && waiting_.empty() && !covariance_due_; });
}

void ReconstructionWorker::Reset() {
  std::lock_guard<std::mutex> lock(mutex_);
  waiting_.clear();
  snapshot_.reset();
  if (running_) {
    reset_ = true;  // the thread starts afresh once its keyframe is done
  } else {
    Forget();
  }
}

int64_t ReconstructionWorker::dropped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return dropped_;
}

void ReconstructionWorker::Reconstruct(const pipeline::Keyframe& keyframe, bool budgeted) {
  rec_.Add(keyframe);
  if (options_.pose_covariance) {
    const std::vector<core::Station> stations = rec_.Stations();
    const std::vector<int64_t> covered = rec_.CoveredUtimes();
    const int64_t uncovered = std::count_if(stations.begin(), stations.end(), [&](const core::Station& st) {
      return !std::binary_search(covered.begin(), covered.end(), st.utime);
    });
    const int64_t n = static_cast<int64_t>(stations.size());
    if (20 * uncovered > n && (covariance_keyframes_ < 0 || 20 * (KeyframesAdded() - covariance_keyframes_) >= n)) {
      covariance_due_ = true;
    }
    // Near the tenth a full status allows (core::CalibrateStations), the budget gives way:
    // the status should not drop for want of CPU.
    if (covariance_due_ && 100 * uncovered >= 8 * n) budgeted = false;
  }
  if (covariance_due_) UpdateCovariance(budgeted);
  Publish();
}

int64_t ReconstructionWorker::KeyframesAdded() const {
  return rec_.reconstruction().first_keyframe + static_cast<int64_t>(rec_.reconstruction().keyframes.size());
}

void ReconstructionWorker::UpdateCovariance(bool budgeted) {
  const CpuBudget::Clock::time_point now = CpuBudget::Clock::now();
  if (budgeted && !covariance_budget_.Allows(now)) return;  // still due: Run waits for the budget
  const double cpu0 = CpuBudget::ThreadCpuSeconds();
  rec_.UpdateCovariance();
  covariance_budget_.Spent(now, CpuBudget::ThreadCpuSeconds() - cpu0);
  covariance_keyframes_ = KeyframesAdded();
  covariance_due_ = false;
}

void ReconstructionWorker::Publish() {
  ReconstructionSnapshot s;
  s.stations = rec_.Stations();
  s.keyframes = KeyframesAdded();
  s.covariances = std::make_shared<const std::vector<core::CameraPoseCovariance>>(rec_.Covariances());
  s.segments = rec_.reconstruction().segments;
  s.segments_used = static_cast<int>(rec_.UsedSegments().size());
  // The newest that status_t carries: a daemon that loses tracking often for weeks would
  // otherwise copy every reason ever given with each keyframe.
  const std::vector<std::string>& reasons = rec_.reconstruction().segment_reasons;
  const size_t from = reasons.size() - std::min(reasons.size(), io::kMaxStatusSegmentReasons);
  s.segment_reasons.assign(reasons.begin() + static_cast<long>(from), reasons.end());
  s.notes = rec_.Notes();
  std::lock_guard<std::mutex> lock(mutex_);
  if (!reset_) snapshot_ = std::move(s);
}

void ReconstructionWorker::Forget() {
  rec_ = pipeline::KeyframeReconstruction(camera_, options_, max_stations_);
  covariance_keyframes_ = -1;
  covariance_due_ = false;
  covariance_budget_.Reset();
}

void ReconstructionWorker::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  const auto has_work = [this] { return stop_ || !waiting_.empty() || (covariance_due_ && settle_); };
  while (true) {
    if (covariance_due_) {
      changed_.wait_until(lock, covariance_budget_.next(), has_work);
    } else {
      changed_.wait(lock, has_work);
    }
    if (stop_) return;
    std::optional<pipeline::Keyframe> keyframe;
    if (!waiting_.empty()) {
      keyframe = std::move(waiting_.front());
      waiting_.pop_front();
    } else if (!covariance_due_) {
      continue;
    }
    running_ = true;
    const bool budgeted = !settle_;
    lock.unlock();
    if (keyframe) {
      Reconstruct(*keyframe, budgeted);
    } else {
      // The update the budget held back, keyframes or not.
      UpdateCovariance(budgeted);
      Publish();
    }
    lock.lock();
    running_ = false;
    if (reset_) {
      Forget();
      reset_ = false;
    }
    changed_.notify_all();
  }
}

}  // namespace handeye::daemon
