#pragma once

#include <cstdio>
#include <cstdlib>

// Always-on internal check of the vision module (docs/architecture.md, "Errors"): a caller bug
// or a broken invariant, never bad user input. Prints condition, file:line and message, then
// aborts.
#define HANDEYE_VISION_CHECK(condition, message)                                         \
  do {                                                                                   \
    if (!(condition)) {                                                                  \
      std::fprintf(stderr, "%s:%d: check failed: %s: %s\n", __FILE__, __LINE__, #condition, \
                   (message));                                                           \
      std::abort();                                                                      \
    }                                                                                    \
  } while (false)
