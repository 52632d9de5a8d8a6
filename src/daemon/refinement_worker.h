#pragma once

#include <condition_variable>
#include <mutex>
#include <optional>
#include <thread>

#include "handeye/core/motion.h"
#include "handeye/pipeline/station_estimator.h"

namespace handeye::daemon {

/// One thread that runs pipeline::StationEstimator::Refine on the jobs it is given, one at a
/// time, so that the daemon's main loop keeps publishing while a refinement over hundreds of
/// stations takes its tens of milliseconds. The job is a copy: the thread shares nothing with
/// the estimator but the job's const covariances (shared, never written). The main thread
/// submits a job when the worker is idle and takes the result
/// when it is done (polling: it runs its loop anyway).
class RefinementWorker {
 public:
  struct Result {
    pipeline::RefinementJob job;
    pipeline::RefinementOutcome outcome;
    double cpu_seconds = 0.0;  ///< the refinement's, on the worker thread (CpuBudget)
  };

  RefinementWorker(core::Setup setup, const pipeline::EstimatorPolicy& policy);
  /// Finishes the job in hand, then stops the thread.
  ~RefinementWorker();
  RefinementWorker(const RefinementWorker&) = delete;
  RefinementWorker& operator=(const RefinementWorker&) = delete;

  /// A job submitted and its result not yet taken.
  bool Busy() const;
  /// Precondition (aborts): not Busy().
  void Submit(pipeline::RefinementJob job);
  /// The result, once the job is done; nullopt while it runs or when there is none.
  std::optional<Result> TakeResult();
  /// Blocks until the submitted job is done (at once when there is none).
  void Wait();

 private:
  void Run();

  const core::Setup setup_;
  const pipeline::EstimatorPolicy policy_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::optional<pipeline::RefinementJob> job_;  // submitted, not yet started
  std::optional<Result> result_;                // done, not yet taken
  bool running_ = false;                        // the thread is refining
  bool stop_ = false;
  std::thread thread_;  // last: started once the members above exist
};

}  // namespace handeye::daemon
