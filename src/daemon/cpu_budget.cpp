#include "cpu_budget.h"

#include <time.h>

namespace handeye::daemon {

void CpuBudget::Spent(Clock::time_point began, double cpu_seconds) {
  if (!(fraction_ > 0.0 && fraction_ < 1.0) || !(cpu_seconds > 0.0)) return;
  next_ = began + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(cpu_seconds / fraction_));
}

double CpuBudget::ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

}  // namespace handeye::daemon
