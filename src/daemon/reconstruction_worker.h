#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "cpu_budget.h"
#include "handeye/core/motion.h"
#include "handeye/io/lcm_outputs.h"
#include "handeye/pipeline/keyframe_reconstruction.h"
#include "handeye/pipeline/station_taker.h"

namespace handeye::daemon {

/// What the targetless reconstruction gives after a keyframe: the stations of the segment in
/// use and the segments' story, for the estimator and status_t.
struct ReconstructionSnapshot {
  std::vector<core::Station> stations;
  /// The joint covariances of their camera poses (StationEstimator::Revise's), shared with
  /// the refinement jobs; usually fewer than a twentieth of the stations lack one, and an
  /// update is made regardless of the budget once 8 % do (one the points do not hold fails).
  std::shared_ptr<const std::vector<core::CameraPoseCovariance>> covariances;
  int64_t keyframes = 0;  ///< keyframes reconstructed so far
  int segments = 0;
  int segments_used = 0;
  std::vector<std::string> segment_reasons;  ///< why each of the newest segments began (io::kMaxStatusSegmentReasons)
  std::vector<std::string> notes;  ///< the segments left out, one line each
};

/// The targetless reconstruction (pipeline::KeyframeReconstruction) as a stage: keyframes in,
/// snapshots out. With a thread (Threaded) the pose of each keyframe, its triangulation and
/// bundle adjustment run off the frame path and keyframes queue while one is reconstructed
/// (bounded: the oldest waiting is dropped and counted); inline (replays, tests) Submit does
/// the work. Either way the stations are the same: keyframes are taken in order. With
/// options.pose_covariance the open segment's joint covariance is updated when more than a
/// twentieth of the stations lack one, and at most once per twentieth added (a Cholesky
/// factorisation cubic in the keyframes); with the thread, also no more of its core than
/// cpu_fraction over time (CpuBudget), unless 8 % of the stations lack one: an update that
/// has to wait runs when the budget allows, keyframes or not, and a snapshot follows it. So
/// on the thread which stations a covariance covers, and so the sigma, depend on timing;
/// inline they do not. Members the worker changes while it runs (rec_, covariance_*) are
/// touched by Reset only while it does not.
class ReconstructionWorker {
 public:
  enum class Threading { kInline, kThreaded };
  /// Throws std::invalid_argument for invalid options or camera.
  ReconstructionWorker(const vision::CameraModel& camera, const vision::ReconstructionOptions& options,
                       int max_stations, Threading threading, double cpu_fraction = 1.0, int max_waiting = 64);
  /// Finishes the keyframe in hand, then stops the thread (waiting keyframes are not done).
  ~ReconstructionWorker();
  ReconstructionWorker(const ReconstructionWorker&) = delete;
  ReconstructionWorker& operator=(const ReconstructionWorker&) = delete;

  void Submit(pipeline::Keyframe keyframe);
  /// The newest snapshot not yet taken (nullopt when nothing changed).
  std::optional<ReconstructionSnapshot> TakeSnapshot();
  /// Keyframes waiting or being reconstructed.
  bool Busy() const;
  /// Blocks until every submitted keyframe is reconstructed.
  void Wait();
  /// Blocks until every submitted keyframe is reconstructed and a covariance update that is
  /// due has run, the budget waived from now on (a stop: the last estimate should rest on it).
  void Settle();
  /// Forgets the reconstruction (a reset): the next keyframe starts a new one.
  void Reset();
  int64_t dropped() const;

 private:
  void Run();
  // With the lock not held (the worker's, or inline the caller's).
  void Reconstruct(const pipeline::Keyframe& keyframe, bool budgeted);
  // The covariance update when due and the budget allows (`budgeted`: the thread's).
  void UpdateCovariance(bool budgeted);
  void Publish();
  void Forget();  // a fresh reconstruction (Reset)
  int64_t KeyframesAdded() const;

  const vision::CameraModel camera_;
  const vision::ReconstructionOptions options_;
  const int max_stations_;
  const int max_waiting_;
  pipeline::KeyframeReconstruction rec_;  // the worker thread's (inline: the caller's)
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<pipeline::Keyframe> waiting_;
  std::optional<ReconstructionSnapshot> snapshot_;
  bool running_ = false;
  bool reset_ = false;  // Reset() asked while running
  bool stop_ = false;
  bool settle_ = false;  // Settle() asked: covariance updates no longer wait for the budget
  int64_t dropped_ = 0;
  // The worker's (inline: the caller's); Reset clears them.
  int64_t covariance_keyframes_ = -1;  // keyframes added at the last covariance update
  bool covariance_due_ = false;        // an update is due and waits for the budget
  CpuBudget covariance_budget_;
  std::thread thread_;  // last: started once the members above exist; empty inline
};

}  // namespace handeye::daemon
