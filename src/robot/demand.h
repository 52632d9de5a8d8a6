#pragma once

#include <cstdio>
#include <cstdlib>

namespace handeye::robot::internal {

/// Always-on precondition check (docs/architecture.md, "Errors"): a caller bug, not bad user
/// input. Prints the condition, file:line and message to stderr, then aborts.
inline void Demand(bool condition, const char* expression, const char* file, int line,
                   const char* message) {
  if (condition) return;
  std::fprintf(stderr, "%s:%d: precondition failed: %s: %s\n", file, line, expression, message);
  std::abort();
}

}  // namespace handeye::robot::internal

#define HANDEYE_ROBOT_DEMAND(condition, message) \
  ::handeye::robot::internal::Demand((condition), #condition, __FILE__, __LINE__, (message))
