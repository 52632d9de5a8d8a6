#include "reconstruction_worker.h"

#include <algorithm>
#include <unordered_set>
#include <utility>

namespace handeye::daemon {

ReconstructionWorker::ReconstructionWorker(const vision::CameraModel& camera,
                                           const vision::ReconstructionOptions& options,
                                           int max_stations, Threading threading, int max_waiting)
    : camera_(camera),
      options_(options),
      max_stations_(max_stations),
      max_waiting_(max_waiting),
      rec_(camera, options, max_stations) {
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
    Reconstruct(keyframe);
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

void ReconstructionWorker::Reset() {
  std::lock_guard<std::mutex> lock(mutex_);
  waiting_.clear();
  snapshot_.reset();
  if (running_) {
    reset_ = true;  // the thread starts afresh once its keyframe is done
  } else {
    rec_ = pipeline::KeyframeReconstruction(camera_, options_, max_stations_);
    covariance_keyframes_ = -1;
  }
}

int64_t ReconstructionWorker::dropped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return dropped_;
}

namespace {

// Stations whose utime no covariance covers.
int Uncovered(const std::vector<core::Station>& stations, const std::vector<core::CameraPoseCovariance>& covariances) {
  std::unordered_set<int64_t> covered;
  for (const core::CameraPoseCovariance& c : covariances) covered.insert(c.utimes.begin(), c.utimes.end());
  return static_cast<int>(std::count_if(stations.begin(), stations.end(),
                                        [&](const core::Station& s) { return covered.count(s.utime) == 0; }));
}

}  // namespace

void ReconstructionWorker::Reconstruct(const pipeline::Keyframe& keyframe) {
  rec_.Add(keyframe);
  ReconstructionSnapshot s;
  s.stations = rec_.Stations();
  s.keyframes = rec_.reconstruction().first_keyframe +
                static_cast<int64_t>(rec_.reconstruction().keyframes.size());
  std::vector<core::CameraPoseCovariance> covariances = rec_.Covariances();
  const int64_t n = static_cast<int64_t>(s.stations.size());
  if (options_.pose_covariance && 20 * Uncovered(s.stations, covariances) > n &&
      (covariance_keyframes_ < 0 || 20 * (s.keyframes - covariance_keyframes_) >= n)) {
    rec_.UpdateCovariance();
    covariance_keyframes_ = s.keyframes;
    covariances = rec_.Covariances();
  }
  s.covariances = std::make_shared<const std::vector<core::CameraPoseCovariance>>(std::move(covariances));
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

void ReconstructionWorker::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    changed_.wait(lock, [this] { return stop_ || !waiting_.empty(); });
    if (stop_) return;
    pipeline::Keyframe keyframe = std::move(waiting_.front());
    waiting_.pop_front();
    running_ = true;
    lock.unlock();
    Reconstruct(keyframe);
    lock.lock();
    running_ = false;
    if (reset_) {
      rec_ = pipeline::KeyframeReconstruction(camera_, options_, max_stations_);
      covariance_keyframes_ = -1;
      reset_ = false;
    }
    changed_.notify_all();
  }
}

}  // namespace handeye::daemon
