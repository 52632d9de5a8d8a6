#include "refinement_worker.h"

#include <cstdio>
#include <cstdlib>
#include <utility>

#include "cpu_budget.h"

namespace handeye::daemon {

RefinementWorker::RefinementWorker(core::Setup setup, const pipeline::EstimatorPolicy& policy)
    : setup_(setup), policy_(policy), thread_([this] { Run(); }) {}

RefinementWorker::~RefinementWorker() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

bool RefinementWorker::Busy() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return job_.has_value() || running_ || result_.has_value();
}

void RefinementWorker::Submit(pipeline::RefinementJob job) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (job_ || running_ || result_) {
      std::fprintf(stderr, "RefinementWorker::Submit: a job is already in hand\n");
      std::abort();
    }
    job_ = std::move(job);
  }
  changed_.notify_all();
}

std::optional<RefinementWorker::Result> RefinementWorker::TakeResult() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::optional<Result> out = std::move(result_);
  result_.reset();
  return out;
}

void RefinementWorker::Wait() {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [this] { return !job_ && !running_; });
}

void RefinementWorker::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    changed_.wait(lock, [this] { return stop_ || job_.has_value(); });
    if (!job_) return;  // stopping with nothing left to do
    pipeline::RefinementJob job = std::move(*job_);
    job_.reset();
    running_ = true;
    lock.unlock();
    const double cpu0 = CpuBudget::ThreadCpuSeconds();
    pipeline::RefinementOutcome outcome = pipeline::StationEstimator::Refine(job, setup_, policy_);
    const double cpu = CpuBudget::ThreadCpuSeconds() - cpu0;
    lock.lock();
    running_ = false;
    result_ = Result{std::move(job), std::move(outcome), cpu};
    changed_.notify_all();
    if (stop_) return;
  }
}

}  // namespace handeye::daemon
