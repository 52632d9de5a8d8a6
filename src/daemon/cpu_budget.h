#pragma once

#include <chrono>

namespace handeye::daemon {

/// A background task's share of one core over time, so that the live daemon's cost stays
/// bounded however many stations it holds (a refinement or a covariance update over 200
/// stations is a cubic factorisation): after a run that took c seconds of its thread's CPU,
/// the next may begin c / fraction seconds (steady clock) after that run began. A fraction of
/// 1 or more, or 0 and below, sets no limit. Not thread-safe.
class CpuBudget {
 public:
  using Clock = std::chrono::steady_clock;

  explicit CpuBudget(double fraction = 1.0) : fraction_(fraction) {}

  bool Allows(Clock::time_point now) const { return now >= next_; }
  /// When the next run may begin.
  Clock::time_point next() const { return next_; }
  /// A run that began at `began` took `cpu_seconds` of its thread's CPU.
  void Spent(Clock::time_point began, double cpu_seconds);
  /// Forgets the runs so far (the next may begin at once).
  void Reset() { next_ = Clock::time_point::min(); }

  /// The calling thread's CPU time, seconds.
  static double ThreadCpuSeconds();

 private:
  double fraction_;
  Clock::time_point next_ = Clock::time_point::min();
};

}  // namespace handeye::daemon
